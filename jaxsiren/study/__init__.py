"""A configured study end to end: configurations (`config`) and figures (`plotting`), the
library's objects built from a configuration (`assemble`), the forecast as a
differentiable function of the design (`design`) and its optimiser (`optimise`), the
paper's analyses (`pipeline`) and worked design studies (`design_studies`), and the
paper reproduced as a list of stages (`report`)."""
