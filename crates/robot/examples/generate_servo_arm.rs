//! Writes `urdf/servo_arm.urdf`, the project's own 6-DOF arm, to stdout:
//!
//! ```text
//! cargo run --release -p servo-robot --example generate_servo_arm > urdf/servo_arm.urdf
//! ```
//!
//! Kinematics: the public UR5 DH parameters in the standard UR convention
//! `T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`. URDF link `i` carries the frame
//! `F_(i-1) Rz(q_i)` (DH frame `i - 1` turned by its joint), so joint `i + 1`
//! sits at the constant `Tz(d_i) Tx(a_i) Rx(alpha_i)` = `xyz="a_i 0 d_i" rpy="alpha_i 0 0"`
//! and turns about its own `z`. The fixed `flange_joint` adds `Tz(d_6)`: the
//! `flange` link is DH frame 6, `z` along the flange normal (ROS `tool0`).
//!
//! Numbers are written with Rust's shortest round-trip formatting (at most 17
//! significant digits), so the file parses back to the very f64 values used here.
//! Masses are the published UR5 link masses; inertias are those of a uniform solid
//! cylinder of the link's mass with the dimensions of the link's main tube, about
//! its centre (a plausible diagonal tensor in the link axes). The `tests` of
//! `servo-robot` check that the committed file equals this program's output.

use std::f64::consts::{FRAC_PI_2, PI};
use std::fmt::Write;

/// UR5 DH parameters (m, rad), index 0 is joint 1.
pub const D: [f64; 6] = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823];
pub const A: [f64; 6] = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0];
pub const ALPHA: [f64; 6] = [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0];

/// The axis of a primitive cylinder in its link frame.
#[derive(Clone, Copy)]
enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    /// The `rpy` that turns a URDF cylinder (along its local z) onto this axis.
    fn rpy(self) -> [f64; 3] {
        match self {
            Axis::X => [0.0, FRAC_PI_2, 0.0],
            Axis::Y => [FRAC_PI_2, 0.0, 0.0],
            Axis::Z => [0.0, 0.0, 0.0],
        }
    }
}

struct Cylinder {
    radius: f64,
    length: f64,
    centre: [f64; 3],
    axis: Axis,
    material: &'static str,
}

struct LinkSpec {
    name: &'static str,
    mass: f64,
    /// The shapes; the first one is the main tube whose solid-cylinder inertia is used.
    shapes: Vec<Cylinder>,
}

fn cyl(radius: f64, length: f64, centre: [f64; 3], axis: Axis, material: &'static str) -> Cylinder {
    Cylinder {
        radius,
        length,
        centre,
        axis,
        material,
    }
}

fn links() -> Vec<LinkSpec> {
    let [d1, _, _, d4, d5, d6] = D;
    let (a2, a3) = (A[1], A[2]);
    vec![
        LinkSpec {
            name: "base_link",
            // Not among the six published moving-link masses: the UR5 base's 4 kg.
            mass: 4.0,
            shapes: vec![cyl(0.075, 0.06, [0.0, 0.0, 0.03], Axis::Z, "servo_dark")],
        },
        LinkSpec {
            name: "shoulder_link",
            mass: 3.7,
            shapes: vec![
                cyl(0.06, 0.12, [0.0, 0.0, d1 - 0.01], Axis::Z, "servo_grey"),
                cyl(0.06, 0.12, [0.0, 0.0, d1], Axis::Y, "servo_grey"),
            ],
        },
        LinkSpec {
            name: "upper_arm_link",
            mass: 8.393,
            shapes: vec![
                cyl(0.054, -a2, [a2 / 2.0, 0.0, 0.0], Axis::X, "servo_blue"),
                cyl(0.06, 0.12, [0.0, 0.0, 0.0], Axis::Z, "servo_grey"),
                cyl(0.05, 0.1, [a2, 0.0, 0.0], Axis::Z, "servo_grey"),
            ],
        },
        LinkSpec {
            name: "forearm_link",
            mass: 2.275,
            shapes: vec![
                cyl(0.04, -a3, [a3 / 2.0, 0.0, 0.0], Axis::X, "servo_blue"),
                cyl(0.04, 0.09, [a3, 0.0, 0.0], Axis::Z, "servo_grey"),
            ],
        },
        LinkSpec {
            name: "wrist_1_link",
            mass: 1.219,
            shapes: vec![
                cyl(0.04, d4, [0.0, 0.0, d4 / 2.0], Axis::Z, "servo_grey"),
                cyl(0.04, 0.09, [0.0, 0.0, d4], Axis::Y, "servo_grey"),
            ],
        },
        LinkSpec {
            name: "wrist_2_link",
            mass: 1.219,
            shapes: vec![
                cyl(0.04, d5, [0.0, 0.0, d5 / 2.0], Axis::Z, "servo_grey"),
                cyl(0.04, 0.09, [0.0, 0.0, d5], Axis::Y, "servo_grey"),
            ],
        },
        LinkSpec {
            name: "wrist_3_link",
            mass: 0.1879,
            shapes: vec![cyl(
                0.0375,
                0.025,
                [0.0, 0.0, d6 - 0.0125],
                Axis::Z,
                "servo_dark",
            )],
        },
    ]
}

/// Shortest round-trip decimal of each component, space separated.
fn v3(v: [f64; 3]) -> String {
    format!("{} {} {}", v[0], v[1], v[2])
}

/// Principal moments of a uniform solid cylinder, in the link axes.
fn cylinder_inertia(mass: f64, c: &Cylinder) -> [f64; 3] {
    let axial = mass * c.radius * c.radius / 2.0;
    let transverse = mass * (3.0 * c.radius * c.radius + c.length * c.length) / 12.0;
    match c.axis {
        Axis::X => [axial, transverse, transverse],
        Axis::Y => [transverse, axial, transverse],
        Axis::Z => [transverse, transverse, axial],
    }
}

fn write_link(out: &mut String, link: &LinkSpec) {
    let main = &link.shapes[0];
    let [ixx, iyy, izz] = cylinder_inertia(link.mass, main);
    writeln!(out, "  <link name=\"{}\">", link.name).unwrap();
    writeln!(out, "    <inertial>").unwrap();
    writeln!(
        out,
        "      <origin xyz=\"{}\" rpy=\"0 0 0\"/>",
        v3(main.centre)
    )
    .unwrap();
    writeln!(out, "      <mass value=\"{}\"/>", link.mass).unwrap();
    writeln!(
        out,
        "      <inertia ixx=\"{ixx}\" ixy=\"0\" ixz=\"0\" iyy=\"{iyy}\" iyz=\"0\" izz=\"{izz}\"/>"
    )
    .unwrap();
    writeln!(out, "    </inertial>").unwrap();
    for (element, with_material) in [("visual", true), ("collision", false)] {
        for shape in &link.shapes {
            writeln!(out, "    <{element}>").unwrap();
            writeln!(
                out,
                "      <origin xyz=\"{}\" rpy=\"{}\"/>",
                v3(shape.centre),
                v3(shape.axis.rpy())
            )
            .unwrap();
            writeln!(
                out,
                "      <geometry><cylinder radius=\"{}\" length=\"{}\"/></geometry>",
                shape.radius, shape.length
            )
            .unwrap();
            if with_material {
                writeln!(out, "      <material name=\"{}\"/>", shape.material).unwrap();
            }
            writeln!(out, "    </{element}>").unwrap();
        }
    }
    writeln!(out, "  </link>").unwrap();
}

/// The whole URDF document.
pub fn servo_arm_urdf() -> String {
    let joint_names = [
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "elbow_joint",
        "wrist_1_joint",
        "wrist_2_joint",
        "wrist_3_joint",
    ];
    let efforts = [150.0, 150.0, 150.0, 28.0, 28.0, 28.0];
    let links = links();
    let mut out = String::new();
    out.push_str("<?xml version=\"1.0\"?>\n");
    out.push_str(
        // XML comments may not contain "--": the command is in the generator's doc.
        "<!-- servo_arm: a UR5-class 6-DOF arm written for servo25d (UR5 DH kinematics and\n     \
         link masses). GENERATED by crates/robot/examples/generate_servo_arm.rs; edit the\n     \
         generator, not this file. -->\n",
    );
    out.push_str("<robot name=\"servo_arm\">\n");
    for (name, rgba) in [
        ("servo_blue", "0.18 0.38 0.72 1"),
        ("servo_grey", "0.75 0.75 0.75 1"),
        ("servo_dark", "0.15 0.15 0.15 1"),
    ] {
        writeln!(
            out,
            "  <material name=\"{name}\"><color rgba=\"{rgba}\"/></material>"
        )
        .unwrap();
    }
    for link in &links {
        write_link(&mut out, link);
    }
    out.push_str("  <link name=\"flange\"/>\n");
    for i in 0..6 {
        // Joint i + 1 sits at DH frame i of the previous link: identity for joint 1.
        let (xyz, rpy) = if i == 0 {
            ([0.0; 3], [0.0; 3])
        } else {
            ([A[i - 1], 0.0, D[i - 1]], [ALPHA[i - 1], 0.0, 0.0])
        };
        let limit = if i == 2 { PI } else { 2.0 * PI };
        writeln!(
            out,
            "  <joint name=\"{}\" type=\"revolute\">",
            joint_names[i]
        )
        .unwrap();
        writeln!(out, "    <parent link=\"{}\"/>", links[i].name).unwrap();
        writeln!(out, "    <child link=\"{}\"/>", links[i + 1].name).unwrap();
        writeln!(out, "    <origin xyz=\"{}\" rpy=\"{}\"/>", v3(xyz), v3(rpy)).unwrap();
        out.push_str("    <axis xyz=\"0 0 1\"/>\n");
        writeln!(
            out,
            "    <limit lower=\"{}\" upper=\"{limit}\" effort=\"{}\" velocity=\"{PI}\"/>",
            -limit, efforts[i]
        )
        .unwrap();
        out.push_str("  </joint>\n");
    }
    // DH frame 6 = wrist_3_link frame translated by d6 (a6 = 0, alpha6 = 0).
    out.push_str("  <joint name=\"flange_joint\" type=\"fixed\">\n");
    out.push_str("    <parent link=\"wrist_3_link\"/>\n    <child link=\"flange\"/>\n");
    writeln!(
        out,
        "    <origin xyz=\"{}\" rpy=\"0 0 0\"/>",
        v3([A[5], 0.0, D[5]])
    )
    .unwrap();
    out.push_str("  </joint>\n</robot>\n");
    out
}

#[allow(dead_code)] // the tests include this file for `servo_arm_urdf` only
fn main() {
    print!("{}", servo_arm_urdf());
}
