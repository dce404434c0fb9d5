//! The one module with `unsafe`: a thin owner of a MuJoCo `mjModel` / `mjData` pair.
//!
//! Everything above this module is safe Rust. Invariants kept here:
//! - `model` and `data` are non-null, created together, freed together, and `data` was made
//!   from `model`; sizes read from the model therefore bound every slice handed out.
//! - The model is never resized after loading (only `eq_data` values are written), so slices
//!   borrowed from `&self` stay valid for the borrow.
//! - Models load from a file or from XML text placed in a MuJoCo virtual file system, which is
//!   freed once the model is compiled (MuJoCo keeps no reference to it).
//! - MuJoCo's warning callback is replaced by a silent one; warnings are read back from
//!   `mjData.warning` counters and surface as [`dynagoal_core::SimWarning`] values.

use dynagoal_core::SimWarning;
use mujoco_rs::mujoco_c as ffi;
use std::ffi::{CStr, CString, c_char};
use std::path::Path;
use std::sync::Once;

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("MuJoCo could not load {path}: {message}")]
    Load { path: String, message: String },
    #[error("MuJoCo model has no {kind} named {name:?}")]
    MissingName { kind: &'static str, name: String },
    #[error("MuJoCo could not allocate data for the model")]
    Data,
}

/// The object kinds dynagoal looks up by name (at construction only, never per step).
#[derive(Clone, Copy, Debug)]
pub enum ObjectKind {
    Joint,
    Site,
}

impl ObjectKind {
    fn raw(self) -> i32 {
        (match self {
            ObjectKind::Joint => ffi::mjtObj::mjOBJ_JOINT,
            ObjectKind::Site => ffi::mjtObj::mjOBJ_SITE,
        }) as i32
    }

    fn label(self) -> &'static str {
        match self {
            ObjectKind::Joint => "joint",
            ObjectKind::Site => "site",
        }
    }
}

pub struct Sim {
    model: *mut ffi::mjModel,
    data: *mut ffi::mjData,
}

// SAFETY: `Sim` owns its model and data exclusively; MuJoCo keeps no thread-local state for them,
// so moving the pair to another thread is sound. It is not `Sync`.
unsafe impl Send for Sim {}

impl Drop for Sim {
    fn drop(&mut self) {
        // SAFETY: both pointers came from mj_makeData / mj_loadXML and are freed exactly once.
        unsafe {
            ffi::mj_deleteData(self.data);
            ffi::mj_deleteModel(self.model);
        }
    }
}

unsafe extern "C" fn silent_warning(_message: *const c_char) {}

fn install_silent_warning_handler() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // SAFETY: written once, before any model is loaded by this process's dynagoal code;
        // MuJoCo reads the pointer when it raises a warning.
        unsafe {
            ffi::mju_user_warning = Some(silent_warning);
        }
    });
}

const ERROR_BUFFER_LEN: usize = 1000;
const WARNING_COUNT: usize = 7;

/// An owned MuJoCo virtual file system, deleted on drop. Boxed so that the `mjVFS` MuJoCo
/// initialised never moves while in use.
struct Vfs(Box<ffi::mjVFS>);

impl Vfs {
    fn new() -> Self {
        let mut vfs = Box::new(ffi::mjVFS {
            impl_: std::ptr::null_mut(),
        });
        // SAFETY: `vfs` is writable memory the size of mjVFS; mj_defaultVFS allocates its
        // implementation, which `Drop` frees with mj_deleteVFS.
        unsafe { ffi::mj_defaultVFS(&mut *vfs) };
        Self(vfs)
    }

    /// Adds an in-memory file; MuJoCo copies the bytes.
    fn add_buffer(&mut self, name: &CStr, bytes: &[u8]) -> Result<(), String> {
        let size = i32::try_from(bytes.len()).map_err(|_| "file is over 2 GiB".to_string())?;
        // SAFETY: the VFS is initialised; `name` is NUL-terminated; `bytes` holds `size` bytes,
        // copied by MuJoCo before it returns.
        let status = unsafe {
            ffi::mj_addBufferVFS(&mut *self.0, name.as_ptr(), bytes.as_ptr().cast(), size)
        };
        match status {
            0 => Ok(()),
            status => Err(format!("mj_addBufferVFS failed with status {status}")),
        }
    }

    fn as_ptr(&self) -> *const ffi::mjVFS {
        &*self.0
    }
}

impl Drop for Vfs {
    fn drop(&mut self) {
        // SAFETY: initialised by mj_defaultVFS in `new` and deleted exactly once, here.
        unsafe { ffi::mj_deleteVFS(&mut *self.0) }
    }
}

impl Sim {
    /// Loads an MJCF file; included files and meshes resolve relative to it.
    pub fn load_xml(path: &Path) -> Result<Self, SimError> {
        let label = path.display().to_string();
        let c_path =
            CString::new(path.as_os_str().as_encoded_bytes()).map_err(|_| SimError::Load {
                path: label.clone(),
                message: "path contains a NUL byte".into(),
            })?;
        Self::load_with(&label, &c_path, None)
    }

    /// Loads an MJCF model held in memory (a generated maze): the text is put in a MuJoCo
    /// virtual file system under `name` and loaded from there, so nothing touches the disk. The
    /// model may not include other files or meshes.
    pub fn load_xml_string(name: &str, xml: &str) -> Result<Self, SimError> {
        let load_error = |message: String| SimError::Load {
            path: name.to_string(),
            message,
        };
        let c_name =
            CString::new(name).map_err(|_| load_error("name contains a NUL byte".into()))?;
        let mut vfs = Vfs::new();
        vfs.add_buffer(&c_name, xml.as_bytes())
            .map_err(load_error)?;
        Self::load_with(name, &c_name, Some(&vfs))
    }

    fn load_with(label: &str, file: &CStr, vfs: Option<&Vfs>) -> Result<Self, SimError> {
        install_silent_warning_handler();
        let mut error = [0 as c_char; ERROR_BUFFER_LEN];
        let vfs_ptr = vfs.map_or(std::ptr::null(), Vfs::as_ptr);
        // SAFETY: `file` is NUL-terminated; `vfs_ptr` is null or an initialised VFS that outlives
        // the call; the error buffer's length is passed.
        let model = unsafe {
            ffi::mj_loadXML(
                file.as_ptr(),
                vfs_ptr,
                error.as_mut_ptr(),
                ERROR_BUFFER_LEN as i32,
            )
        };
        if model.is_null() {
            // SAFETY: MuJoCo NUL-terminates the message within the buffer.
            let message = unsafe { CStr::from_ptr(error.as_ptr()) }
                .to_string_lossy()
                .into_owned();
            return Err(SimError::Load {
                path: label.to_string(),
                message,
            });
        }
        // SAFETY: model is a valid, freshly loaded model.
        let data = unsafe { ffi::mj_makeData(model) };
        if data.is_null() {
            // SAFETY: model is valid and not referenced elsewhere.
            unsafe { ffi::mj_deleteModel(model) };
            return Err(SimError::Data);
        }
        Ok(Self { model, data })
    }

    /// The raw model and data, for the rendering module (`render.rs`), which keeps the same
    /// rules; `&mut self` keeps the access exclusive while the pointers are used.
    pub(crate) fn raw_model_mut(&mut self) -> *mut ffi::mjModel {
        self.model
    }
    pub(crate) fn raw_data_mut(&mut self) -> *mut ffi::mjData {
        self.data
    }

    fn m(&self) -> &ffi::mjModel {
        // SAFETY: non-null and valid for the life of self (module invariant).
        unsafe { &*self.model }
    }

    fn d(&self) -> &ffi::mjData {
        // SAFETY: as for `m`.
        unsafe { &*self.data }
    }

    fn d_mut(&mut self) -> &mut ffi::mjData {
        // SAFETY: as for `m`; `&mut self` makes the access exclusive.
        unsafe { &mut *self.data }
    }

    pub fn id(&self, kind: ObjectKind, name: &str) -> Result<usize, SimError> {
        let missing = || SimError::MissingName {
            kind: kind.label(),
            name: name.to_string(),
        };
        let c_name = CString::new(name).map_err(|_| missing())?;
        // SAFETY: valid model, NUL-terminated name.
        let id = unsafe { ffi::mj_name2id(self.model, kind.raw(), c_name.as_ptr()) };
        usize::try_from(id).map_err(|_| missing())
    }

    pub fn name(&self, kind: ObjectKind, id: usize) -> Option<String> {
        // SAFETY: valid model; MuJoCo returns NULL for an out-of-range id.
        let name = unsafe { ffi::mj_id2name(self.model, kind.raw(), id as i32) };
        (!name.is_null()).then(|| {
            unsafe { CStr::from_ptr(name) }
                .to_string_lossy()
                .into_owned()
        })
    }

    pub fn timestep(&self) -> f64 {
        self.m().opt.timestep
    }
    pub fn nq(&self) -> usize {
        self.m().nq as usize
    }
    pub fn nv(&self) -> usize {
        self.m().nv as usize
    }
    pub fn nu(&self) -> usize {
        self.m().nu as usize
    }
    pub fn njnt(&self) -> usize {
        self.m().njnt as usize
    }
    pub fn nmocap(&self) -> usize {
        self.m().nmocap as usize
    }
    pub fn nbody(&self) -> usize {
        self.m().nbody as usize
    }

    fn model_slice<T>(&self, ptr: *const T, len: usize) -> &[T] {
        // SAFETY: `ptr` is a model array of `len` elements (callers pass the size MuJoCo
        // documents for that array); the model is never resized.
        unsafe { std::slice::from_raw_parts(ptr, len) }
    }

    fn data_slice(&self, ptr: *const f64, len: usize) -> &[f64] {
        // SAFETY: as `model_slice`, for mjData arrays sized by the model.
        unsafe { std::slice::from_raw_parts(ptr, len) }
    }

    fn data_slice_mut(&mut self, ptr: *mut f64, len: usize) -> &mut [f64] {
        // SAFETY: as `data_slice`; `&mut self` makes it exclusive.
        unsafe { std::slice::from_raw_parts_mut(ptr, len) }
    }

    pub fn jnt_qposadr(&self, joint: usize) -> usize {
        self.model_slice(self.m().jnt_qposadr, self.njnt())[joint] as usize
    }
    pub fn jnt_dofadr(&self, joint: usize) -> usize {
        self.model_slice(self.m().jnt_dofadr, self.njnt())[joint] as usize
    }
    pub fn actuator_biastype(&self, actuator: usize) -> i32 {
        self.model_slice(self.m().actuator_biastype, self.nu())[actuator]
    }
    /// The joint an actuator drives (`actuator_trnid[i, 0]`).
    pub fn actuator_joint(&self, actuator: usize) -> usize {
        self.model_slice(self.m().actuator_trnid, 2 * self.nu())[2 * actuator] as usize
    }
    pub fn body_mocapid(&self, body: usize) -> Option<usize> {
        let id = self.model_slice(self.m().body_mocapid, self.m().nbody as usize)[body];
        usize::try_from(id).ok()
    }

    /// (body1, body2) of every weld equality, in model order.
    pub fn weld_bodies(&self) -> Vec<(usize, usize)> {
        let neq = self.m().neq as usize;
        let types = self.model_slice(self.m().eq_type, neq);
        let obj1 = self.model_slice(self.m().eq_obj1id, neq);
        let obj2 = self.model_slice(self.m().eq_obj2id, neq);
        (0..neq)
            .filter(|&i| types[i] == ffi::mjtEq::mjEQ_WELD as i32)
            .map(|i| (obj1[i] as usize, obj2[i] as usize))
            .collect()
    }

    /// Sets the first 7 `eq_data` values of every weld to an identity pose, as Gymnasium-Robotics'
    /// `reset_mocap_welds` does (the row is `mjNEQDATA` wide; the rest is left alone).
    pub fn reset_weld_poses(&mut self) {
        let neq = self.m().neq as usize;
        let row = ffi::mjNEQDATA as usize;
        let types = self.model_slice(self.m().eq_type, neq).to_vec();
        // SAFETY: eq_data holds neq x mjNEQDATA values; &mut self makes the write exclusive.
        let eq_data = unsafe { std::slice::from_raw_parts_mut((*self.model).eq_data, neq * row) };
        for (i, &eq_type) in types.iter().enumerate() {
            if eq_type == ffi::mjtEq::mjEQ_WELD as i32 {
                eq_data[i * row..i * row + 7].copy_from_slice(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
            }
        }
    }

    pub fn time(&self) -> f64 {
        self.d().time
    }
    pub fn set_time(&mut self, time: f64) {
        self.d_mut().time = time;
    }
    pub fn qpos(&self) -> &[f64] {
        self.data_slice(self.d().qpos, self.nq())
    }
    pub fn qpos_mut(&mut self) -> &mut [f64] {
        let (ptr, len) = (self.d().qpos, self.nq());
        self.data_slice_mut(ptr, len)
    }
    pub fn qvel(&self) -> &[f64] {
        self.data_slice(self.d().qvel, self.nv())
    }
    pub fn qvel_mut(&mut self) -> &mut [f64] {
        let (ptr, len) = (self.d().qvel, self.nv());
        self.data_slice_mut(ptr, len)
    }
    pub fn ctrl_mut(&mut self) -> &mut [f64] {
        let (ptr, len) = (self.d().ctrl, self.nu());
        self.data_slice_mut(ptr, len)
    }
    pub fn mocap_pos_mut(&mut self) -> &mut [f64] {
        let (ptr, len) = (self.d().mocap_pos, 3 * self.nmocap());
        self.data_slice_mut(ptr, len)
    }
    pub fn mocap_quat_mut(&mut self) -> &mut [f64] {
        let (ptr, len) = (self.d().mocap_quat, 4 * self.nmocap());
        self.data_slice_mut(ptr, len)
    }
    pub fn body_xpos(&self, body: usize) -> [f64; 3] {
        let all = self.data_slice(self.d().xpos, 3 * self.m().nbody as usize);
        all[3 * body..3 * body + 3].try_into().expect("3 values")
    }
    pub fn body_xquat(&self, body: usize) -> [f64; 4] {
        let all = self.data_slice(self.d().xquat, 4 * self.m().nbody as usize);
        all[4 * body..4 * body + 4].try_into().expect("4 values")
    }
    pub fn site_xpos(&self, site: usize) -> [f64; 3] {
        let all = self.data_slice(self.d().site_xpos, 3 * self.m().nsite as usize);
        all[3 * site..3 * site + 3].try_into().expect("3 values")
    }
    /// Row-major 3x3 orientation of a site.
    pub fn site_xmat(&self, site: usize) -> [f64; 9] {
        let all = self.data_slice(self.d().site_xmat, 9 * self.m().nsite as usize);
        all[9 * site..9 * site + 9].try_into().expect("9 values")
    }

    /// External forces on every body's centre of mass (`cfrc_ext`, nbody x 6, torque then force),
    /// as last computed by [`Sim::rne_post_constraint`]; `mj_step` alone leaves it stale.
    pub fn cfrc_ext(&self) -> &[f64] {
        self.data_slice(self.d().cfrc_ext, 6 * self.nbody())
    }

    /// Site Jacobians (3 x nv each, row-major) into caller buffers.
    pub fn jac_site(&self, site: usize, jacp: &mut [f64], jacr: &mut [f64]) {
        let nv = self.nv();
        assert!(
            jacp.len() == 3 * nv && jacr.len() == 3 * nv,
            "Jacobian buffers must be 3 x nv"
        );
        // SAFETY: valid model/data; buffers hold 3 x nv values as mj_jacSite requires.
        unsafe {
            ffi::mj_jacSite(
                self.model,
                self.data,
                jacp.as_mut_ptr(),
                jacr.as_mut_ptr(),
                site as i32,
            )
        }
    }

    pub fn step(&mut self) {
        // SAFETY: valid model and data.
        unsafe { ffi::mj_step(self.model, self.data) }
    }
    /// `mj_rnePostConstraint`: fills `cacc`, `cfrc_int` and `cfrc_ext` from the current state.
    pub fn rne_post_constraint(&mut self) {
        // SAFETY: valid model and data.
        unsafe { ffi::mj_rnePostConstraint(self.model, self.data) }
    }
    pub fn forward(&mut self) {
        // SAFETY: valid model and data.
        unsafe { ffi::mj_forward(self.model, self.data) }
    }
    pub fn reset_data(&mut self) {
        // SAFETY: valid model and data.
        unsafe { ffi::mj_resetData(self.model, self.data) }
    }

    /// MuJoCo's warning counters (`mjData.warning[i].number`), indexed by `mjtWarning`.
    pub fn warning_counts(&self) -> [i32; WARNING_COUNT] {
        std::array::from_fn(|i| self.d().warning[i].number)
    }
}

/// The most serious warning whose counter grew between two readings.
pub fn new_warning(
    before: &[i32; WARNING_COUNT],
    after: &[i32; WARNING_COUNT],
) -> Option<SimWarning> {
    use ffi::mjtWarning::*;
    let grew = |w: ffi::mjtWarning| after[w as usize] > before[w as usize];
    if grew(mjWARN_BADQPOS) || grew(mjWARN_BADQVEL) || grew(mjWARN_BADQACC) || grew(mjWARN_BADCTRL)
    {
        Some(SimWarning::Unstable)
    } else if grew(mjWARN_CONTACTFULL) || grew(mjWARN_CNSTRFULL) {
        Some(SimWarning::ArenaFull)
    } else if after.iter().zip(before).any(|(a, b)| a > b) {
        Some(SimWarning::Other)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FALLING_BOX: &str = r#"<mujoco><worldbody><body><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body></worldbody></mujoco>"#;

    #[test]
    fn a_blown_up_state_is_reported_as_an_unstable_warning_not_a_crash() {
        let mut sim = Sim::load_xml_string("falling_box.xml", FALLING_BOX).unwrap();
        let before = sim.warning_counts();
        sim.step();
        assert_eq!(
            new_warning(&before, &sim.warning_counts()),
            None,
            "a normal step warns nothing"
        );
        // Velocities beyond MuJoCo's limit make it warn and reset the state.
        sim.qvel_mut()[0] = 1e20;
        let before = sim.warning_counts();
        sim.step();
        assert_eq!(
            new_warning(&before, &sim.warning_counts()),
            Some(SimWarning::Unstable)
        );
        assert!(
            sim.qvel().iter().all(|v| v.is_finite() && v.abs() < 1e10),
            "MuJoCo reset the state"
        );
    }

    #[test]
    fn load_errors_name_the_problem() {
        let error = Sim::load_xml_string("broken.xml", "<mujoco><worldbody><body>")
            .err()
            .unwrap();
        assert!(error.to_string().contains("broken.xml"), "{error}");
        assert!(Sim::load_xml(Path::new("/nonexistent/model.xml")).is_err());
    }
}
