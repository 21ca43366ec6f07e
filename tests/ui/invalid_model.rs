// The YAML parses but the model is invalid: one compile error per problem.
gearforge::controller!("tests/ui/models/invalid.yaml");

fn main() {}
