// The model is valid but the design fails: beta is below the disturbance bound.
gearforge::controller!(mod c = "tests/ui/models/bad_design.yaml", precision = f32);

fn main() {}
