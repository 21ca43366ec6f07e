// A precision other than f32 or f64.
gearforge::controller!(mod c = "models/two_wheel.yaml", precision = f16);

fn main() {}
