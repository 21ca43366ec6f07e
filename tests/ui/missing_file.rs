// The model file does not exist.
gearforge::controller!(mod c = "tests/ui/models/does_not_exist.yaml");

fn main() {}
