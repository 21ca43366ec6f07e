// An option `controller!` does not know.
gearforge::controller!(mod c = "models/two_wheel.yaml", lang = c);

fn main() {}
