//! The sim-only edge: scene control and ground truth (a real driver does not offer it).

use iceoryx2::prelude::ZeroCopySend;

use super::FixedText;
/// Sim-only control requests (`sim/control`): a real driver does not offer this service.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimRequestKind {
    /// Drop `object_count` random objects with `seed` after clearing the table and bin.
    Reset = 1,
    /// Clear, then load the scene file at `path`.
    LoadScene = 2,
    /// Report where the objects are: counts, and each object's pose and size (evaluation and
    /// the oracle ceiling only).
    GroundTruth = 3,
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct SimControlRequest {
    pub request_id: u64,
    /// A [`SimRequestKind`] code.
    pub kind: u32,
    pub object_count: u32,
    pub seed: u64,
    pub path: FixedText,
}

/// Most objects a [`SimControlResponse`] reports one by one ([`SimControlResponse::objects`]).
pub const MAX_TRUTH_OBJECTS: usize = 64;

/// Shape codes of [`ObjectTruth::shape`]: the simulator's block set (VPG's 8 shapes).
pub mod object_shape {
    /// Not a known shape (an empty slot, or a simulator newer than this contract).
    pub const UNKNOWN: u32 = 0;
    pub const CUBE: u32 = 1;
    pub const BRICK: u32 = 2;
    pub const PLANK: u32 = 3;
    pub const PILLAR: u32 = 4;
    pub const SLAB: u32 = 5;
    pub const CYLINDER: u32 = 6;
    pub const PRISM: u32 = 7;
    pub const HALF_DISC: u32 = 8;

    /// The scene-file name of a shape code ("unknown" for any other code).
    pub fn name(code: u32) -> &'static str {
        match code {
            CUBE => "cube",
            BRICK => "brick",
            PLANK => "plank",
            PILLAR => "pillar",
            SLAB => "slab",
            CYLINDER => "cylinder",
            PRISM => "prism",
            HALF_DISC => "half-disc",
            _ => "unknown",
        }
    }
}

/// Ground truth of one object: where it is, how it is turned and how big it is.
///
/// **Sim-only, for evaluation and the oracle ceiling only.** A real cell has no such answer:
/// no deployable policy (model, heuristic) may ever read it.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
pub struct ObjectTruth {
    /// Centre of the object's local bounding box, world frame (m).
    pub position_m: [f32; 3],
    /// Object-to-world rotation, unit quaternion (x, y, z, w).
    pub orientation_xyzw: [f32; 4],
    /// Half sizes (m) of the object's axis-aligned bounding box in its own frame, scale
    /// applied: the object is contained in the box ±`half_extents_m` about `position_m`,
    /// turned by `orientation_xyzw`.
    pub half_extents_m: [f32; 3],
    /// An [`object_shape`] code.
    pub shape: u32,
    pub _pad: u32,
}

/// The answer to a [`SimControlRequest`]: outcome and the scene's ground truth after it.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
pub struct SimControlResponse {
    pub request_id: u64,
    pub ok: u8,
    pub _pad: [u8; 3],
    pub objects_total: u32,
    pub objects_in_workspace: u32,
    pub objects_in_bin: u32,
    pub objects_elsewhere: u32,
    pub _pad2: u32,
    pub error: FixedText,
    /// Valid entries of `objects`: `min(objects_total, MAX_TRUTH_OBJECTS)`.
    ///
    /// **Sim-only, for evaluation and the oracle ceiling only**, like `objects`: never read
    /// by a deployable policy.
    pub object_count: u32,
    pub _pad3: u32,
    /// Every object's pose and size (the first `object_count`, in the simulator's order; the
    /// rest default). Filled in every answer, whatever the request kind.
    pub objects: [ObjectTruth; MAX_TRUTH_OBJECTS],
}

impl Default for SimControlResponse {
    fn default() -> Self {
        Self {
            request_id: 0,
            ok: 0,
            _pad: [0; 3],
            objects_total: 0,
            objects_in_workspace: 0,
            objects_in_bin: 0,
            objects_elsewhere: 0,
            _pad2: 0,
            error: FixedText::default(),
            object_count: 0,
            _pad3: 0,
            objects: [ObjectTruth::default(); MAX_TRUTH_OBJECTS],
        }
    }
}

impl SimControlResponse {
    /// The valid object entries (`object_count`, clamped to the array: a corrupt count reads
    /// no further).
    pub fn truth(&self) -> &[ObjectTruth] {
        let n = (self.object_count as usize).min(MAX_TRUTH_OBJECTS);
        &self.objects[..n]
    }
}

impl crate::transport::Request for SimControlRequest {
    fn set_request_id(&mut self, id: u64) {
        self.request_id = id;
    }
}

impl crate::transport::Answer for SimControlResponse {
    fn request_id(&self) -> u64 {
        self.request_id
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sim_control_response_layout_is_explicit() {
        use std::mem::{align_of, offset_of, size_of};
        assert_eq!(size_of::<ObjectTruth>(), 48);
        assert_eq!(align_of::<ObjectTruth>(), 4);
        assert_eq!(offset_of!(ObjectTruth, orientation_xyzw), 12);
        assert_eq!(offset_of!(ObjectTruth, half_extents_m), 28);
        assert_eq!(offset_of!(ObjectTruth, shape), 40);
        // Every byte is a named field: no implicit padding anywhere.
        assert_eq!(offset_of!(SimControlResponse, error), 32);
        assert_eq!(offset_of!(SimControlResponse, object_count), 32 + 256);
        assert_eq!(offset_of!(SimControlResponse, objects), 32 + 256 + 8);
        assert_eq!(
            size_of::<SimControlResponse>(),
            32 + 256 + 8 + MAX_TRUTH_OBJECTS * 48
        );
        assert_eq!(
            size_of::<SimControlResponse>() % align_of::<SimControlResponse>(),
            0
        );
    }

    #[test]
    fn sim_control_response_default_and_truth_slice() {
        let mut r = SimControlResponse::default();
        assert_eq!((r.ok, r.object_count), (0, 0));
        assert!(r.truth().is_empty());
        assert!(r.objects.iter().all(|o| *o == ObjectTruth::default()));
        r.object_count = 2;
        r.objects[1].shape = object_shape::BRICK;
        assert_eq!(r.truth().len(), 2);
        assert_eq!(object_shape::name(r.truth()[1].shape), "brick");
        r.object_count = 9999;
        assert_eq!(r.truth().len(), MAX_TRUTH_OBJECTS);
        assert_eq!(object_shape::name(99), "unknown");
    }
}
