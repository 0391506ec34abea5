//! Rigid transforms and the tree of them a ROS rig publishes on `/tf` and `/tf_static`
//! (`tf2_msgs/TFMessage`): each transform places a child frame in its parent frame, and a head's
//! pose in the map's common frame is the chain of transforms between the two.
//!
//! A transform maps a point given in the child frame to the parent frame, as p_parent =
//! R(q)·p_child + t, with q a unit quaternion (x, y, z, w), as `geometry_msgs/Transform` has it
//! (REP 103). The pose of a frame in another one is the transform from the first to the second,
//! so its translation is the frame's origin and its rotation the frame's orientation, which is
//! what the contract's head pose holds (a head faces along its own +x).

use std::collections::HashMap;

/// A rotation and a translation: child-frame coordinates to parent-frame coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    pub translation: [f64; 3],
    /// A unit quaternion (x, y, z, w).
    pub rotation: [f64; 4],
}

impl Transform {
    pub const IDENTITY: Transform = Transform {
        translation: [0.0; 3],
        rotation: [0.0, 0.0, 0.0, 1.0],
    };

    /// A transform with its quaternion scaled to unit length; `None` for a zero or non-finite
    /// quaternion, which is no rotation.
    pub fn new(translation: [f64; 3], rotation: [f64; 4]) -> Option<Transform> {
        let length = rotation.iter().map(|c| c * c).sum::<f64>().sqrt();
        if !(length.is_finite() && length > 1e-9) || translation.iter().any(|c| !c.is_finite()) {
            return None;
        }
        Some(Transform {
            translation,
            rotation: rotation.map(|c| c / length),
        })
    }

    /// `self` after `inner`: a point of `inner`'s child frame, in `self`'s parent frame.
    pub fn then_inner(&self, inner: &Transform) -> Transform {
        let rotated = rotate(self.rotation, inner.translation);
        Transform {
            translation: [
                self.translation[0] + rotated[0],
                self.translation[1] + rotated[1],
                self.translation[2] + rotated[2],
            ],
            rotation: multiply(self.rotation, inner.rotation),
        }
    }

    /// Parent-frame coordinates back to child-frame ones.
    pub fn inverse(&self) -> Transform {
        let [x, y, z, w] = self.rotation;
        let conjugate = [-x, -y, -z, w];
        let back = rotate(conjugate, self.translation);
        Transform {
            translation: [-back[0], -back[1], -back[2]],
            rotation: conjugate,
        }
    }
}

/// The Hamilton product a·b: the rotation b, then a.
fn multiply(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

/// A vector rotated by a unit quaternion: v + 2w(u × v) + 2u × (u × v), u = (x, y, z).
fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [x, y, z, w] = q;
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let u = [x, y, z];
    let uv = cross(u, v);
    let uuv = cross(u, uv);
    [
        v[0] + 2.0 * (w * uv[0] + uuv[0]),
        v[1] + 2.0 * (w * uv[1] + uuv[1]),
        v[2] + 2.0 * (w * uv[2] + uuv[2]),
    ]
}

/// Chains longer than this are refused: real trees are a few frames deep, and a tree a
/// recording made cyclic (a → b → a) must not loop.
const MAX_CHAIN: usize = 64;

/// A frame of a [`TfTree`], by its place in the tree: a rig's frame names are looked up once per
/// transform received, and the chain from a head to the common frame is then walked by index,
/// where it cost a hash of each name on the way at every pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameId(usize);

/// The latest transform of each child frame, as received on every tf topic of the replay; none
/// expires, as ROS keeps `/tf_static`'s for the whole session.
#[derive(Debug, Clone, Default)]
pub struct TfTree {
    /// Frame name (without a leading `/`) → its place in `frames`.
    ids: HashMap<String, FrameId>,
    frames: Vec<Frame>,
}

#[derive(Debug, Clone)]
struct Frame {
    name: String,
    /// The frame's parent and its place there; none for a frame that is only ever a parent (or
    /// a reference no transform has named yet): a root.
    parent: Option<(FrameId, Transform)>,
}

impl TfTree {
    /// The frame named `name` (ROS 1 names may start with `/`, which tf2 ignores), added as a
    /// root if no transform has named it yet.
    pub fn frame(&mut self, name: &str) -> FrameId {
        self.frame_hinted(name, None)
    }

    /// [`Self::frame`], given the frame the caller expects `name` to be: a tracker sends the
    /// same frames in the same order at its frame rate, so comparing one name is enough where
    /// looking it up would hash it.
    pub fn frame_hinted(&mut self, name: &str, hint: Option<FrameId>) -> FrameId {
        let name = name.trim_start_matches('/');
        if let Some(hint) = hint.filter(|hint| self.frames[hint.0].name == name) {
            return hint;
        }
        if let Some(&id) = self.ids.get(name) {
            return id;
        }
        let id = FrameId(self.frames.len());
        self.frames.push(Frame {
            name: name.to_string(),
            parent: None,
        });
        self.ids.insert(name.to_string(), id);
        id
    }

    /// The name of a frame of this tree.
    pub fn name(&self, frame: FrameId) -> &str {
        &self.frames[frame.0].name
    }

    /// Keeps `transform` as `child`'s place in `parent`; the child's frame.
    pub fn insert(&mut self, parent: &str, child: &str, transform: Transform) -> FrameId {
        self.insert_hinted(parent, child, None, transform)
    }

    /// [`Self::insert`], given the frame the caller expects `child` to be
    /// ([`Self::frame_hinted`]).
    pub fn insert_hinted(
        &mut self,
        parent: &str,
        child: &str,
        hint: Option<FrameId>,
        transform: Transform,
    ) -> FrameId {
        let child = self.frame_hinted(child, hint);
        // A tracker sends the same frames at its frame rate: the parent is looked up only when
        // it is not the one the child had.
        let parent = match self.frames[child.0].parent {
            Some((known, _)) if self.frames[known.0].name == parent.trim_start_matches('/') => {
                known
            }
            _ => self.frame(parent),
        };
        self.frames[child.0].parent = Some((parent, transform));
        child
    }

    /// The pose of `frame` in `reference`: the transform from `frame` to `reference` through
    /// their common ancestor.
    pub fn pose(&self, frame: FrameId, reference: FrameId) -> Result<Transform, Unposed> {
        let (root, in_root) = self.to_root(frame)?;
        let (reference_root, reference_in_root) = self.to_root(reference)?;
        if root != reference_root {
            return Err(Unposed::NotConnected);
        }
        Ok(reference_in_root.inverse().then_inner(&in_root))
    }

    /// The root of `frame`'s tree and `frame`'s pose in it.
    fn to_root(&self, mut frame: FrameId) -> Result<(FrameId, Transform), Unposed> {
        let mut pose = Transform::IDENTITY;
        // One look more than there are links: the last finds the root.
        for _ in 0..=MAX_CHAIN {
            match self.frames[frame.0].parent {
                None => return Ok((frame, pose)),
                Some((parent, transform)) => {
                    pose = transform.then_inner(&pose);
                    frame = parent;
                }
            }
        }
        Err(Unposed::TooLong)
    }
}

/// Why a frame has no pose in another.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unposed {
    /// The transforms so far do not connect the two.
    NotConnected,
    /// A chain of parents longer than [`MAX_CHAIN`] links, or a cycle.
    TooLong,
}

impl std::fmt::Display for Unposed {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            Unposed::NotConnected => f.write_str("is not connected to"),
            Unposed::TooLong => write!(
                f,
                "has a chain of more than {MAX_CHAIN} parent frames (or a cycle) on the way to"
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HALF: f64 = std::f64::consts::FRAC_1_SQRT_2;

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        a.iter().zip(&b).all(|(a, b)| (a - b).abs() < 1e-12)
    }

    fn close4(a: [f64; 4], b: [f64; 4]) -> bool {
        a.iter().zip(&b).all(|(a, b)| (a - b).abs() < 1e-12)
    }

    /// A quarter turn about z: (0, 0, sin 45°, cos 45°).
    fn quarter_z() -> [f64; 4] {
        [0.0, 0.0, HALF, HALF]
    }

    #[test]
    fn a_quarter_turn_about_z_takes_x_to_y() {
        assert!(close(rotate(quarter_z(), [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0]));
        // Two quarter turns are a half turn: (0, 0, 1, 0), x to −x.
        let half = multiply(quarter_z(), quarter_z());
        assert!(close4(half, [0.0, 0.0, 1.0, 0.0]), "{half:?}");
        assert!(close(rotate(half, [1.0, 0.0, 0.0]), [-1.0, 0.0, 0.0]));
        // A quarter turn about y takes x to −z (right-handed: z to x, x to −z).
        let about_y = [0.0, HALF, 0.0, HALF];
        assert!(close(rotate(about_y, [1.0, 0.0, 0.0]), [0.0, 0.0, -1.0]));
    }

    #[test]
    fn a_face_seen_by_a_turned_camera_is_placed_in_the_world() {
        // The camera stands at (1, 0, 0) in the world, turned a quarter about z (it looks along
        // the world's +y); a face 2 m straight ahead of it, facing back at it (a half turn).
        let mut tree = TfTree::default();
        tree.insert(
            "world",
            "camera",
            Transform::new([1.0, 0.0, 0.0], quarter_z()).unwrap(),
        );
        tree.insert(
            "/camera",
            "face_a",
            Transform::new([2.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]).unwrap(),
        );
        let (face, world, camera) = (
            tree.frame("face_a"),
            tree.frame("/world"),
            tree.frame("camera"),
        );
        assert_eq!(
            tree.name(world),
            "world",
            "the leading slash is not part of the name"
        );
        let pose = tree.pose(face, world).unwrap();
        // (1, 0, 0) + R_z(90°)(2, 0, 0) = (1, 2, 0); a quarter then a half turn is three
        // quarters: (0, 0, sin 135°, cos 135°) = (0, 0, √½, −√½), facing the world's −y.
        assert!(close(pose.translation, [1.0, 2.0, 0.0]), "{pose:?}");
        assert!(close4(pose.rotation, [0.0, 0.0, HALF, -HALF]), "{pose:?}");
        assert!(close(
            rotate(pose.rotation, [1.0, 0.0, 0.0]),
            [0.0, -1.0, 0.0]
        ));
        // In the camera's own frame the face is where the transform put it.
        let in_camera = tree.pose(face, camera).unwrap();
        assert!(close(in_camera.translation, [2.0, 0.0, 0.0]));
        // The world's origin in the face's frame, through the inverse: from the face at
        // (1, 2, 0) the origin is (−1, −2, 0) away in world axes; the face's +x is the world's −y
        // and its +y the world's +x, so the origin is at (2, −1, 0) in the face's axes.
        let world_in_face = tree.pose(world, face).unwrap();
        assert!(
            close(world_in_face.translation, [2.0, -1.0, 0.0]),
            "{world_in_face:?}"
        );
        let elsewhere = tree.frame("elsewhere");
        assert_eq!(tree.pose(face, elsewhere), Err(Unposed::NotConnected));
        assert!(
            tree.pose(elsewhere, elsewhere).is_ok(),
            "a frame is where it is"
        );
    }

    #[test]
    fn a_frame_that_changes_parent_is_placed_through_its_new_one() {
        let mut tree = TfTree::default();
        let world = tree.frame("world");
        tree.insert(
            "world",
            "left",
            Transform::new([0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]).unwrap(),
        );
        tree.insert(
            "world",
            "right",
            Transform::new([0.0, -1.0, 0.0], [0.0, 0.0, 0.0, 1.0]).unwrap(),
        );
        let step = Transform::new([1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]).unwrap();
        let face = tree.insert("left", "face", step);
        assert!(close(
            tree.pose(face, world).unwrap().translation,
            [1.0, 1.0, 0.0]
        ));
        // The same id, handed over to the other camera: (0, −1, 0) + (1, 0, 0).
        assert_eq!(tree.insert("/right", "/face", step), face);
        assert!(close(
            tree.pose(face, world).unwrap().translation,
            [1.0, -1.0, 0.0]
        ));
        // And back, its parent's name with a slash this time.
        tree.insert("/left", "face", step);
        assert!(close(
            tree.pose(face, world).unwrap().translation,
            [1.0, 1.0, 0.0]
        ));
    }

    #[test]
    fn a_hint_is_taken_only_when_it_names_the_frame() {
        let mut tree = TfTree::default();
        let left = tree.insert("world", "left", Transform::IDENTITY);
        let right = tree.insert("world", "right", Transform::IDENTITY);
        assert_eq!(tree.frame_hinted("left", Some(left)), left);
        assert_eq!(tree.frame_hinted("/left", Some(left)), left);
        // A wrong hint (the tracker's order changed) is looked past.
        assert_eq!(tree.frame_hinted("left", Some(right)), left);
        let step = Transform::new([1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]).unwrap();
        let face = tree.insert_hinted("right", "face", Some(left), step);
        assert_ne!(face, left);
        assert_eq!(tree.name(face), "face");
        let world = tree.frame("world");
        assert!(close(tree.pose(left, world).unwrap().translation, [0.0; 3]));
        assert!(close(
            tree.pose(face, world).unwrap().translation,
            [1.0, 0.0, 0.0]
        ));
    }

    /// A chain is followed for 64 links, and one longer is told from a tree in two parts.
    #[test]
    fn a_chain_longer_than_the_limit_is_said_to_be_so() {
        let chain = |links: usize| {
            let mut tree = TfTree::default();
            let world = tree.frame("world");
            let mut last = world;
            for link in 0..links {
                let parent = if link == 0 {
                    "world".to_string()
                } else {
                    format!("l{link}")
                };
                last = tree.insert(&parent, &format!("l{}", link + 1), Transform::IDENTITY);
            }
            tree.pose(last, world)
        };
        assert!(chain(MAX_CHAIN).is_ok());
        assert_eq!(chain(MAX_CHAIN + 1), Err(Unposed::TooLong));
        assert!(Unposed::TooLong
            .to_string()
            .contains("more than 64 parent frames"));
    }

    #[test]
    fn a_cyclic_tree_and_a_zero_rotation_are_refused() {
        let mut tree = TfTree::default();
        let b = tree.insert("a", "b", Transform::IDENTITY);
        let a = tree.insert("b", "a", Transform::IDENTITY);
        assert_eq!(tree.pose(a, b), Err(Unposed::TooLong));
        assert!(Transform::new([0.0; 3], [0.0; 4]).is_none());
        let scaled = Transform::new([0.0; 3], [0.0, 0.0, 0.0, 2.0]).unwrap();
        assert_eq!(scaled.rotation, [0.0, 0.0, 0.0, 1.0]);
    }
}
