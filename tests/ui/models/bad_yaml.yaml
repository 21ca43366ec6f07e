# Malformed YAML: a flow mapping that is never closed.
name: bad_yaml
description: a model whose YAML does not parse
parameters:
  a: { nominal: 1.0, range: [0.5, 2.0]
normal_form: { order: 1, theta_f: [a], theta_g: 1 }
