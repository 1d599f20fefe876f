"""Application layer: problem files, the pipeline of `tolsynth solve`, the CLI."""
