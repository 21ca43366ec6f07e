//! A generated chain model, shared by the tests and the derivation benchmark.

/// A chain of `n` bodies, meshes and shafts alternating, every stiffness unknown.
pub fn chain_yaml(n: usize) -> String {
    let mut s = format!("name: chain{n}\ndescription: \"chain\"\nparameters:\n");
    for i in 0..n {
        s += &format!(
            "  J{i}: {{ value: {} }}\n  b{i}: {{ value: 0.0{} }}\n",
            1.0 + 0.1 * i as f64,
            i + 1
        );
    }
    for i in 0..n - 1 {
        s += &format!(
            "  r{i}: {{ value: 0.{} }}\n  k{i}: {{ nominal: {}, range: [{}, {}] }}\n",
            i + 2,
            10 + i,
            5 + i,
            20 + i
        );
    }
    s += "train:\n  bodies:\n";
    for i in 0..n {
        s += &format!("    - {{ name: body{i}, inertia: J{i}, damping: b{i} }}\n");
    }
    s += "  couplings:\n";
    for i in 0..n - 1 {
        if i % 2 == 0 {
            s += &format!(
                "    - {{ kind: mesh, from: body{i}, to: body{}, radii: [r{i}, r{i}], stiffness: k{i} }}\n",
                i + 1
            );
        } else {
            s += &format!(
                "    - {{ kind: shaft, from: body{i}, to: body{}, stiffness: k{i} }}\n",
                i + 1
            );
        }
    }
    s += &format!(
        "  input: body0\n  output: body{}\ndisturbance: {{ bound: 0.1 }}\ncontroller:\n  surface: {{ poles: [{}] }}\n  switching: {{ gain: 1 }}\n  adaptation: {{ gain: 1 }}\n  sample_time: 0.001\n",
        n - 1,
        vec!["-1"; 2 * n - 1].join(", ")
    );
    s
}
