//! URDF (through urdf-rs) to a validated [`Robot`].

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, SymmetricEigen, Unit, Vector3};

use crate::mesh::MeshCache;
use crate::resolve::Resolver;
use crate::{
    Collision, Geometry, Inertial, Joint, JointDynamics, JointLimits, JointType, Link, LoadOptions,
    Material, MeshGeometry, MeshLoading, Mimic, Origin, Robot, RobotError, RobotErrorKind, Visual,
    MAX_ROBOT_FILE_BYTES,
};

/// The kinds of robot file the crate reads (docs/CONTRIBUTING.md, "Add a
/// robot format": a new kind is a variant here and an arm in
/// [`Robot::from_file`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotFormat {
    /// A URDF document (any file name but `*.xacro`).
    Urdf,
    /// A `.xacro` file, expanded to URDF by the `xacro` program on PATH.
    Xacro,
}

impl RobotFormat {
    /// The format of the file at `path`, by its name.
    pub fn of(path: &Path) -> RobotFormat {
        if crate::xacro::is_xacro(path) {
            RobotFormat::Xacro
        } else {
            RobotFormat::Urdf
        }
    }
}

impl Robot {
    /// Reads and validates a robot file of any [`RobotFormat`]: a URDF file,
    /// or a `.xacro` file expanded by the `xacro` program with
    /// [`LoadOptions::xacro_args`]. Relative mesh paths resolve against the
    /// file's directory. Every error names `path` and the element.
    pub fn from_file(path: impl AsRef<Path>, options: &LoadOptions) -> Result<Robot, RobotError> {
        let path = path.as_ref();
        let text = match RobotFormat::of(path) {
            RobotFormat::Xacro => crate::xacro::expand(path, &options.xacro_args),
            RobotFormat::Urdf => read_bounded(path),
        }
        .map_err(|kind| RobotError::new(path, kind))?;
        let base_dir = path.parent().unwrap_or(Path::new("."));
        Robot::from_urdf_str(&text, path, base_dir, options)
    }

    /// Reads and validates a URDF document held in memory; `source` names it in
    /// errors and `base_dir` is where relative mesh paths resolve.
    pub fn from_urdf_str(
        text: &str,
        source: impl Into<PathBuf>,
        base_dir: &Path,
        options: &LoadOptions,
    ) -> Result<Robot, RobotError> {
        let file = source.into();
        let fail = |kind| RobotError::new(file.clone(), kind);
        if text.contains("xmlns:xmlns") {
            // urdf-rs writes the document back before parsing it, and its XML
            // writer panics on a binding of the reserved prefix `xmlns` (found
            // by the fuzz target `urdf`).
            return Err(fail(RobotErrorKind::Parse(
                "it binds the reserved prefix `xmlns` (xmlns:xmlns=\"...\"), which XML namespaces forbid; remove that attribute".into(),
            )));
        }
        let urdf = urdf_rs::read_from_string(text)
            .map_err(|e| fail(RobotErrorKind::Parse(e.to_string())))?;
        let mut builder = Builder {
            resolver: Resolver::new(base_dir, options),
            meshes: options.meshes,
            cache: MeshCache::default(),
            warnings: Vec::new(),
            materials: &urdf.materials,
        };
        let robot = builder.build(&urdf, file.clone()).map_err(fail)?;
        Ok(robot)
    }
}

/// Reads at most [`MAX_ROBOT_FILE_BYTES`] (reading, not asking the file's
/// size first, so a file that grows meanwhile is caught too).
fn read_bounded(path: &Path) -> Result<String, RobotErrorKind> {
    use std::io::Read;
    let mut text = String::new();
    std::fs::File::open(path)
        .and_then(|file| {
            file.take(MAX_ROBOT_FILE_BYTES + 1)
                .read_to_string(&mut text)
        })
        .map_err(RobotErrorKind::Read)?;
    if text.len() as u64 > MAX_ROBOT_FILE_BYTES {
        return Err(RobotErrorKind::TooLarge {
            what: "the file",
            limit_bytes: MAX_ROBOT_FILE_BYTES,
        });
    }
    Ok(text)
}

struct Builder<'a> {
    resolver: Resolver,
    meshes: MeshLoading,
    cache: MeshCache,
    warnings: Vec<String>,
    materials: &'a [urdf_rs::Material],
}

type KindResult<T> = std::result::Result<T, RobotErrorKind>;

impl Builder<'_> {
    fn warn(&mut self, message: String) {
        tracing::warn!("{message}");
        self.warnings.push(message);
    }

    fn build(&mut self, urdf: &urdf_rs::Robot, source: PathBuf) -> KindResult<Robot> {
        if urdf.links.is_empty() {
            return Err(RobotErrorKind::NoLinks);
        }
        let mut link_index = HashMap::new();
        for (i, link) in urdf.links.iter().enumerate() {
            if link_index.insert(link.name.as_str(), i).is_some() {
                return Err(RobotErrorKind::DuplicateLink {
                    link: link.name.clone(),
                });
            }
        }
        let mut joint_index = HashMap::new();
        for (i, joint) in urdf.joints.iter().enumerate() {
            if joint_index.insert(joint.name.as_str(), i).is_some() {
                return Err(RobotErrorKind::DuplicateJoint {
                    joint: joint.name.clone(),
                });
            }
        }
        for material in self.materials {
            if let Some(color) = &material.color {
                check_finite(
                    &format!("<material name=\"{}\">", material.name),
                    "rgba",
                    &color.rgba.0,
                )?;
            }
        }

        let mut links = Vec::with_capacity(urdf.links.len());
        for link in &urdf.links {
            links.push(self.link(link)?);
        }
        let mut joints = Vec::with_capacity(urdf.joints.len());
        for (j, joint) in urdf.joints.iter().enumerate() {
            let find = |role: &'static str, name: &str| {
                link_index
                    .get(name)
                    .copied()
                    .ok_or_else(|| RobotErrorKind::UndefinedLink {
                        joint: joint.name.clone(),
                        role,
                        link: name.to_owned(),
                    })
            };
            let parent = find("parent", &joint.parent.link)?;
            let child = find("child", &joint.child.link)?;
            if parent == child {
                return Err(RobotErrorKind::SelfJoint {
                    joint: joint.name.clone(),
                    link: joint.child.link.clone(),
                });
            }
            if let Some(first) = links[child].parent_joint {
                return Err(RobotErrorKind::TwoParents {
                    link: joint.child.link.clone(),
                    first: urdf.joints[first].name.clone(),
                    second: joint.name.clone(),
                });
            }
            links[child].parent_joint = Some(j);
            links[parent].child_joints.push(j);
            joints.push(self.joint(joint, parent, child, &joint_index)?);
        }

        let roots: Vec<usize> = (0..links.len())
            .filter(|&l| links[l].parent_joint.is_none())
            .collect();
        let [root] = roots[..] else {
            return Err(RobotErrorKind::Roots {
                roots: roots.iter().map(|&l| links[l].name.clone()).collect(),
            });
        };
        // Every link has at most one parent, so links unreachable from the root
        // can only hang in a cycle.
        let mut reached = vec![false; links.len()];
        let mut stack = vec![root];
        while let Some(l) = stack.pop() {
            reached[l] = true;
            stack.extend(links[l].child_joints.iter().map(|&j| joints[j].child));
        }
        let cycle: Vec<String> = (0..links.len())
            .filter(|&l| !reached[l])
            .map(|l| links[l].name.clone())
            .collect();
        if !cycle.is_empty() {
            return Err(RobotErrorKind::Cycle {
                root: links[root].name.clone(),
                links: cycle,
            });
        }

        Ok(Robot {
            name: urdf.name.clone(),
            source,
            links,
            joints,
            root,
            warnings: std::mem::take(&mut self.warnings),
        })
    }

    fn joint(
        &mut self,
        joint: &urdf_rs::Joint,
        parent: usize,
        child: usize,
        joint_index: &HashMap<&str, usize>,
    ) -> KindResult<Joint> {
        let name = &joint.name;
        let joint_type = match joint.joint_type {
            urdf_rs::JointType::Revolute => JointType::Revolute,
            urdf_rs::JointType::Continuous => JointType::Continuous,
            urdf_rs::JointType::Prismatic => JointType::Prismatic,
            urdf_rs::JointType::Fixed => JointType::Fixed,
            urdf_rs::JointType::Floating => JointType::Floating,
            urdf_rs::JointType::Planar => JointType::Planar,
            urdf_rs::JointType::Spherical => JointType::Spherical,
        };
        let origin = origin(&format!("joint `{name}` <origin>"), &joint.origin)?;
        let axis = if joint_type.has_axis() {
            let xyz = joint.axis.xyz.0;
            let v = Vector3::from(xyz);
            let norm = v.norm();
            if !(norm.is_finite() && norm > 0.0) {
                return Err(RobotErrorKind::BadAxis {
                    joint: name.clone(),
                    joint_type: joint_type.as_str(),
                    axis: xyz,
                });
            }
            Some(Unit::new_unchecked(v / norm))
        } else {
            None
        };
        let limits = self.limits(name, joint_type, &joint.limit)?;
        let dynamics = match &joint.dynamics {
            Some(d) => {
                let element = format!("joint `{name}` <dynamics>");
                check_finite(&element, "damping", &[d.damping])?;
                check_finite(&element, "friction", &[d.friction])?;
                Some(JointDynamics {
                    damping: d.damping,
                    friction: d.friction,
                })
            }
            None => None,
        };
        let mimic = match &joint.mimic {
            Some(m) => {
                let target = joint_index.get(m.joint.as_str()).copied().ok_or_else(|| {
                    RobotErrorKind::UndefinedMimicTarget {
                        joint: name.clone(),
                        target: m.joint.clone(),
                    }
                })?;
                let multiplier = m.multiplier.unwrap_or(1.0);
                let offset = m.offset.unwrap_or(0.0);
                let element = format!("joint `{name}` <mimic>");
                check_finite(&element, "multiplier", &[multiplier])?;
                check_finite(&element, "offset", &[offset])?;
                Some(Mimic {
                    joint: target,
                    multiplier,
                    offset,
                })
            }
            None => None,
        };
        Ok(Joint {
            name: name.clone(),
            joint_type,
            parent,
            child,
            origin,
            axis,
            limits,
            dynamics,
            mimic,
        })
    }

    /// `<limit>` for the joint's type. urdf-rs gives the all-zero default both
    /// without `<limit>` and for an explicit all-zero one (before URDF 1.2
    /// omitted attributes read as 0; from 1.2 they read as infinite = none).
    fn limits(
        &mut self,
        joint: &str,
        joint_type: JointType,
        limit: &urdf_rs::JointLimit,
    ) -> KindResult<Option<JointLimits>> {
        let absent = limit.lower == 0.0
            && limit.upper == 0.0
            && limit.effort == 0.0
            && limit.velocity == 0.0;
        let positional = matches!(joint_type, JointType::Revolute | JointType::Prismatic);
        if absent {
            if positional {
                return Err(RobotErrorKind::MissingLimit {
                    joint: joint.to_owned(),
                    joint_type: joint_type.as_str(),
                });
            }
            return Ok(None);
        }
        if joint_type == JointType::Fixed {
            return Ok(None);
        }
        let bad =
            |field: &'static str, value: f64, expected: &'static str| RobotErrorKind::BadLimit {
                joint: joint.to_owned(),
                field,
                value,
                expected,
            };
        let (lower, upper) = if positional {
            // -inf / +inf (URDF >= 1.2, attribute omitted) mean no limit.
            let lower = match limit.lower {
                l if l.is_finite() => Some(l),
                l if l == f64::NEG_INFINITY => None,
                l => return Err(bad("lower", l, "a finite number")),
            };
            let upper = match limit.upper {
                u if u.is_finite() => Some(u),
                u if u == f64::INFINITY => None,
                u => return Err(bad("upper", u, "a finite number")),
            };
            if let (Some(lower), Some(upper)) = (lower, upper) {
                if lower > upper {
                    return Err(RobotErrorKind::InvertedLimits {
                        joint: joint.to_owned(),
                        lower,
                        upper,
                    });
                }
            }
            (lower, upper)
        } else {
            // URDF ignores position limits of continuous (and other) joints.
            (None, None)
        };
        let velocity = match limit.velocity {
            v if v == f64::INFINITY => None,
            v if v.is_finite() && v >= 0.0 => Some(v),
            v => return Err(bad("velocity", v, "a finite number >= 0")),
        };
        let effort = match limit.effort {
            e if e == f64::INFINITY => None,
            0.0 => {
                self.warn(format!(
                    "joint `{joint}`: effort limit 0 read as unknown (files before URDF 1.2 write 0 when they give none)"
                ));
                None
            }
            e if e.is_finite() && e > 0.0 => Some(e),
            e => return Err(bad("effort", e, "a finite number >= 0")),
        };
        Ok(Some(JointLimits {
            lower,
            upper,
            velocity,
            effort,
        }))
    }

    fn link(&mut self, link: &urdf_rs::Link) -> KindResult<Link> {
        let name = &link.name;
        let inertial = self.inertial(name, &link.inertial)?;
        let mut visuals = Vec::with_capacity(link.visual.len());
        for (i, visual) in link.visual.iter().enumerate() {
            let element = element_name("visual", i, visual.name.as_deref());
            visuals.push(Visual {
                name: visual.name.clone(),
                origin: origin(
                    &format!("link `{name}`, {element} <origin>"),
                    &visual.origin,
                )?,
                geometry: self.geometry(name, &element, &visual.geometry)?,
                material: self.material(name, &element, visual.material.as_ref()),
            });
        }
        let mut collisions = Vec::with_capacity(link.collision.len());
        for (i, collision) in link.collision.iter().enumerate() {
            let element = element_name("collision", i, collision.name.as_deref());
            collisions.push(Collision {
                name: collision.name.clone(),
                origin: origin(
                    &format!("link `{name}`, {element} <origin>"),
                    &collision.origin,
                )?,
                geometry: self.geometry(name, &element, &collision.geometry)?,
            });
        }
        Ok(Link {
            name: name.clone(),
            inertial,
            visuals,
            collisions,
            parent_joint: None,
            child_joints: Vec::new(),
        })
    }

    /// urdf-rs fills an omitted `<inertial>` with zeros; that reads as `None`.
    fn inertial(
        &mut self,
        link: &str,
        inertial: &urdf_rs::Inertial,
    ) -> KindResult<Option<Inertial>> {
        let i = &inertial.inertia;
        let moments = [i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz];
        let origin = origin(
            &format!("link `{link}` <inertial> <origin>"),
            &inertial.origin,
        )?;
        let mass = inertial.mass.value;
        if mass == 0.0 && moments.iter().all(|&m| m == 0.0) && origin == Origin::IDENTITY {
            return Ok(None);
        }
        let bad = |what: String| RobotErrorKind::BadInertial {
            link: link.to_owned(),
            what,
        };
        if !(mass.is_finite() && mass >= 0.0) {
            return Err(bad(format!("mass is {mass}; it must be finite and >= 0")));
        }
        if let Some(k) = moments.iter().position(|m| !m.is_finite()) {
            let names = ["ixx", "ixy", "ixz", "iyy", "iyz", "izz"];
            return Err(bad(format!(
                "inertia {} is {}; it must be finite",
                names[k], moments[k]
            )));
        }
        let inertia = Matrix3::new(
            i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
        );
        // Physical tensors have principal moments >= 0 obeying the triangle
        // inequality; real files often miss by a little, so this only warns.
        let mut principal: Vec<f64> = SymmetricEigen::new(inertia)
            .eigenvalues
            .iter()
            .copied()
            .collect();
        principal.sort_by(f64::total_cmp);
        let tolerance = 1e-9 * inertia.trace().abs().max(f64::MIN_POSITIVE);
        if principal[0] < -tolerance || principal[0] + principal[1] < principal[2] - tolerance {
            self.warn(format!(
                "link `{link}`: <inertia> has principal moments {principal:?} kg m^2, not a physical rigid body (each must be >= 0 and at most the sum of the other two)"
            ));
        }
        if mass == 0.0 {
            self.warn(format!(
                "link `{link}`: <inertial> has mass 0 but a non-zero inertia or origin"
            ));
        }
        Ok(Some(Inertial {
            origin,
            mass,
            inertia,
        }))
    }

    fn geometry(
        &mut self,
        link: &str,
        element: &str,
        geometry: &urdf_rs::Geometry,
    ) -> KindResult<Geometry> {
        let bad = |what: String| RobotErrorKind::BadGeometry {
            link: link.to_owned(),
            element: element.to_owned(),
            what,
        };
        let positive = |shape: &str, field: &str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(value)
            } else {
                Err(bad(format!(
                    "<{shape}> {field} is {value}; it must be finite and > 0"
                )))
            }
        };
        Ok(match geometry {
            urdf_rs::Geometry::Box { size } => {
                for &s in size.iter() {
                    positive("box", "size", s)?;
                }
                Geometry::Box {
                    size: Vector3::from(size.0),
                }
            }
            urdf_rs::Geometry::Cylinder { radius, length } => Geometry::Cylinder {
                radius: positive("cylinder", "radius", *radius)?,
                length: positive("cylinder", "length", *length)?,
            },
            urdf_rs::Geometry::Capsule { radius, length } => Geometry::Capsule {
                radius: positive("capsule", "radius", *radius)?,
                length: positive("capsule", "length", *length)?,
            },
            urdf_rs::Geometry::Sphere { radius } => Geometry::Sphere {
                radius: positive("sphere", "radius", *radius)?,
            },
            urdf_rs::Geometry::Mesh { filename, scale } => {
                let scale = Vector3::from(scale.map(|s| s.0).unwrap_or([1.0; 3]));
                if !scale.iter().all(|s| s.is_finite() && *s != 0.0) {
                    return Err(bad(format!(
                        "<mesh filename=\"{filename}\"> scale is {:?}; each component must be finite and non-zero",
                        [scale.x, scale.y, scale.z]
                    )));
                }
                Geometry::Mesh(self.mesh(link, element, filename, scale)?)
            }
        })
    }

    fn mesh(
        &mut self,
        link: &str,
        element: &str,
        filename: &str,
        scale: Vector3<f64>,
    ) -> KindResult<MeshGeometry> {
        let mut geometry = MeshGeometry {
            filename: filename.to_owned(),
            path: None,
            scale,
            mesh: None,
        };
        if self.meshes == MeshLoading::Skip {
            return Ok(geometry);
        }
        let loaded = self.resolver.resolve(filename).and_then(|path| {
            geometry.path = Some(path.clone());
            self.cache.load(&path)
        });
        match loaded {
            Ok(mesh) => geometry.mesh = Some(mesh),
            Err(reason) if self.meshes == MeshLoading::Required => {
                return Err(RobotErrorKind::Mesh {
                    link: link.to_owned(),
                    element: element.to_owned(),
                    filename: filename.to_owned(),
                    reason,
                });
            }
            Err(reason) => self.warn(format!(
                "link `{link}`, {element}: mesh `{filename}` not loaded: {reason}"
            )),
        }
        Ok(geometry)
    }

    /// A visual's material; a name-only reference takes colour and texture from
    /// the top-level `<material>` of that name.
    fn material(
        &mut self,
        link: &str,
        element: &str,
        material: Option<&urdf_rs::Material>,
    ) -> Option<Material> {
        let material = material?;
        let convert = |m: &urdf_rs::Material| Material {
            name: m.name.clone(),
            color: m.color.as_ref().map(|c| c.rgba.0),
            texture: m.texture.as_ref().map(|t| t.filename.clone()),
        };
        if material.color.is_some() || material.texture.is_some() {
            return Some(convert(material));
        }
        if let Some(global) = self.materials.iter().find(|m| m.name == material.name) {
            return Some(convert(global));
        }
        self.warn(format!(
            "link `{link}`, {element}: material `{}` is not defined by a top-level <material>; drawn without colour",
            material.name
        ));
        Some(convert(material))
    }
}

fn element_name(kind: &str, index: usize, name: Option<&str>) -> String {
    match name {
        Some(name) => format!("<{kind}> {index} (`{name}`)"),
        None => format!("<{kind}> {index}"),
    }
}

fn origin(element: &str, pose: &urdf_rs::Pose) -> KindResult<Origin> {
    check_finite(element, "xyz", &pose.xyz.0)?;
    check_finite(element, "rpy", &pose.rpy.0)?;
    Ok(Origin {
        xyz: pose.xyz.0,
        rpy: pose.rpy.0,
    })
}

fn check_finite(element: &str, what: &'static str, values: &[f64]) -> KindResult<()> {
    match values.iter().find(|v| !v.is_finite()) {
        Some(&value) => Err(RobotErrorKind::NonFinite {
            element: element.to_owned(),
            what,
            value,
        }),
        None => Ok(()),
    }
}
