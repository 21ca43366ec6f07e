// The YAML does not parse: the error names the file, line and column.
gearforge::controller!(mod c = "tests/ui/models/bad_yaml.yaml");

fn main() {}
