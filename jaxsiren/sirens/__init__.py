"""Standard sirens: priors on v = cos(iota) and the d_L error they give (`priors`), the
short-GRB counterpart as physics (`counterpart`), source populations (`population`),
detected catalogs (`catalog`) and catalogs streamed to disk in parts (`stream`)."""
