//! Headless frames of a MuJoCo scene: MuJoCo's own renderer (`mjv_*` / `mjr_*`) on an offscreen
//! OpenGL context made with EGL (on a machine without a GPU, Mesa's software rasteriser).
//!
//! The second module with `unsafe` (after [`crate::sim`]), under the same rules. Invariants:
//! - libEGL is opened at run time, never linked, so a machine without it runs everything else;
//!   every failure to get a context is a [`RenderError`] naming the missing piece and the fix,
//!   checked *before* `mjr_makeContext` (whose own errors would end the process).
//! - The GL context is current on the thread that made it from creation to drop, and a
//!   [`Renderer`] never leaves that thread (its raw pointers make it neither `Send` nor `Sync`).
//! - A renderer belongs to one model (MuJoCo uploads the meshes and textures into its context);
//!   rendering another is an error, not a stale picture.
//! - Rendering reads the simulation and writes only MuJoCo's scratch stack in `mjData`
//!   (`mjv_updateScene`) and the model's visual offscreen size; physics and observations are
//!   untouched, so a rendered rollout equals an unrendered one.
//! - The goal marker is the model's target site moved to the goal in the *scene* (Gymnasium moves
//!   `model.site_pos` and calls `mj_forward`; the drawn result is the same).

use crate::sim::Sim;
use khronos_egl as egl;
use mujoco_rs::mujoco_c as ffi;
use std::ffi::{CStr, CString, c_char};

/// Gymnasium's `OffScreenViewer` default of `max_geom`.
const MAX_GEOMS: i32 = 1000;
/// Mesa's `EGL_PLATFORM_SURFACELESS_MESA`: a display that needs no window system.
const PLATFORM_SURFACELESS_MESA: egl::Enum = 0x31DD;
/// libEGL's soname (glvnd's dispatcher on Debian, which picks Mesa or a GPU vendor's driver).
const EGL_LIBRARY: &str = "libEGL.so.1";
/// The Debian packages that provide libEGL with Mesa's software rasteriser.
macro_rules! render_packages {
    () => {
        "libegl1 libegl-mesa0 libgl1-mesa-dri"
    };
}
pub const RENDER_PACKAGES: &str = render_packages!();
const FIX: &str = concat!(
    "on Debian or Ubuntu run `apt-get install ",
    render_packages!(),
    "` (scripts/setup_render.sh does it)"
);

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("rendering needs libEGL.so.1, which could not be loaded ({0}); {FIX}")]
    NoEgl(String),
    #[error("EGL could not make an offscreen OpenGL context ({0}); {FIX}")]
    NoContext(String),
    #[error(
        "the OpenGL context reports version {0:?}; MuJoCo's renderer needs OpenGL 1.5 or later"
    )]
    OldOpenGl(String),
    #[error("frame size {width} x {height} is not allowed: both must be between 16 and 4096")]
    BadSize { width: u32, height: u32 },
    #[error("this renderer was made for another model; make one renderer per environment")]
    OtherModel,
    #[error("MuJoCo could not set up its offscreen framebuffer of {width} x {height}")]
    Framebuffer { width: u32, height: u32 },
}

/// MuJoCo's free camera (`mjvCamera` with `mjCAMERA_FREE`), in its units: metres and degrees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FreeCamera {
    pub lookat: [f64; 3],
    pub distance: f64,
    /// Degrees counter-clockwise from +x, seen from above.
    pub azimuth: f64,
    /// Degrees; negative looks down.
    pub elevation: f64,
}

impl FreeCamera {
    /// Where a world point lands in a `width` x `height` frame (column, row from the top-left;
    /// may be outside the frame), for a vertical field of view `fovy_degrees`; `None` behind the
    /// camera. MuJoCo's free-camera geometry (`mjv_updateCamera`), written out for checking.
    pub fn project(
        &self,
        point: [f64; 3],
        width: u32,
        height: u32,
        fovy_degrees: f64,
    ) -> Option<(f64, f64)> {
        let (azimuth, elevation) = (self.azimuth.to_radians(), self.elevation.to_radians());
        let forward = [
            elevation.cos() * azimuth.cos(),
            elevation.cos() * azimuth.sin(),
            elevation.sin(),
        ];
        let up = [
            -elevation.sin() * azimuth.cos(),
            -elevation.sin() * azimuth.sin(),
            elevation.cos(),
        ];
        let right = [
            forward[1] * up[2] - forward[2] * up[1],
            forward[2] * up[0] - forward[0] * up[2],
            forward[0] * up[1] - forward[1] * up[0],
        ];
        let eye: [f64; 3] = std::array::from_fn(|i| self.lookat[i] - self.distance * forward[i]);
        let relative: [f64; 3] = std::array::from_fn(|i| point[i] - eye[i]);
        let dot = |a: [f64; 3]| (0..3).map(|i| a[i] * relative[i]).sum::<f64>();
        let depth = dot(forward);
        if depth <= 0.0 {
            return None;
        }
        let half_height = (fovy_degrees.to_radians() / 2.0).tan() * depth;
        let half_width = half_height * f64::from(width) / f64::from(height);
        let x = dot(right) / half_width;
        let y = dot(up) / half_height;
        Some((
            (x + 1.0) / 2.0 * f64::from(width),
            (1.0 - y) / 2.0 * f64::from(height),
        ))
    }
}

/// What an environment shows: its simulation and goal marker. Made by [`Renderable::scene`];
/// the fields are the crate's own.
pub struct Scene<'a> {
    pub(crate) sim: &'a mut Sim,
    /// The target site and where the goal puts it in the world.
    pub(crate) goal_marker: Option<(usize, [f64; 3])>,
}

/// An environment that MuJoCo can draw (the Fetch and AntMaze envs).
pub trait Renderable {
    /// The current state as a scene, with the goal marker at the current goal.
    fn scene(&mut self) -> Scene<'_>;
    /// The camera frames are rendered from.
    fn camera(&self) -> FreeCamera;
}

/// A goal environment that can be rendered; [`crate::make_renderable`] builds one by id.
pub trait RenderableEnv: dynagoal_core::GoalEnv + Renderable {}

impl<T: dynagoal_core::GoalEnv + Renderable> RenderableEnv for T {}

/// One RGB frame, rows from the top, 3 bytes a pixel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

impl Frame {
    pub fn pixel(&self, column: u32, row: u32) -> [u8; 3] {
        let start = 3 * (row as usize * self.width as usize + column as usize);
        [self.rgb[start], self.rgb[start + 1], self.rgb[start + 2]]
    }
}

type EglInstance = egl::DynamicInstance<egl::EGL1_4>;

/// An EGL display and a current OpenGL context without a window.
struct GlContext {
    egl: EglInstance,
    display: egl::Display,
    surface: Option<egl::Surface>,
    context: egl::Context,
}

impl GlContext {
    fn new(width: u32, height: u32) -> Result<Self, RenderError> {
        let egl = load_egl(EGL_LIBRARY)?;
        let no_context =
            |what: &str, error: egl::Error| RenderError::NoContext(format!("{what}: {error}"));
        let display = surfaceless_display(&egl)
            // SAFETY: EGL_DEFAULT_DISPLAY is a valid native display for eglGetDisplay.
            .or_else(|| unsafe { egl.get_display(egl::DEFAULT_DISPLAY) })
            .ok_or_else(|| RenderError::NoContext("no EGL display".into()))?;
        egl.initialize(display)
            .map_err(|error| no_context("eglInitialize", error))?;
        egl.bind_api(egl::OPENGL_API)
            .map_err(|error| no_context("eglBindAPI(OpenGL)", error))?;
        // Python MuJoCo's EGL context attributes. Failures below leave the display initialised:
        // it is shared by the process (see Drop).
        let attributes = [
            egl::RED_SIZE,
            8,
            egl::GREEN_SIZE,
            8,
            egl::BLUE_SIZE,
            8,
            egl::ALPHA_SIZE,
            8,
            egl::DEPTH_SIZE,
            24,
            egl::STENCIL_SIZE,
            8,
            egl::COLOR_BUFFER_TYPE,
            egl::RGB_BUFFER,
            egl::SURFACE_TYPE,
            egl::PBUFFER_BIT,
            egl::RENDERABLE_TYPE,
            egl::OPENGL_BIT,
            egl::NONE,
        ];
        let config = egl
            .choose_first_config(display, &attributes)
            .map_err(|error| no_context("eglChooseConfig", error))?
            .ok_or_else(|| RenderError::NoContext("no OpenGL config".into()))?;
        let context = egl
            .create_context(display, config, None, &[egl::NONE])
            .map_err(|error| no_context("eglCreateContext", error))?;
        // Surfaceless first (MuJoCo draws into its own framebuffer); a small pbuffer otherwise.
        let mut surface = None;
        if egl
            .make_current(display, None, None, Some(context))
            .is_err()
        {
            let pbuffer = [
                egl::WIDTH,
                width as i32,
                egl::HEIGHT,
                height as i32,
                egl::NONE,
            ];
            let made = egl
                .create_pbuffer_surface(display, config, &pbuffer)
                .and_then(|made| {
                    egl.make_current(display, Some(made), Some(made), Some(context))?;
                    Ok(made)
                });
            match made {
                Ok(made) => surface = Some(made),
                Err(error) => {
                    let _ = egl.destroy_context(display, context);
                    return Err(no_context("eglMakeCurrent", error));
                }
            }
        }
        let gl = Self {
            egl,
            display,
            surface,
            context,
        };
        gl.check_version()?;
        Ok(gl)
    }

    /// The calling thread's context, made on first use and never destroyed. Every renderer on
    /// a thread shares it (MuJoCo's per-model GL objects live in it side by side): making a
    /// second EGL context after destroying the first crashed Mesa's software rasteriser with
    /// SIGSEGV in the next `mjr_makeContext` / `mjr_render`, which Python users (one process,
    /// envs made and dropped, Gymnasium's `check_env`) would hit.
    fn for_this_thread(width: u32, height: u32) -> Result<&'static GlContext, RenderError> {
        thread_local! {
            static CONTEXT: std::cell::OnceCell<&'static GlContext> = const { std::cell::OnceCell::new() };
        }
        CONTEXT.with(|cell| {
            if let Some(context) = cell.get() {
                return Ok(*context);
            }
            let context: &'static GlContext = Box::leak(Box::new(GlContext::new(width, height)?));
            let _ = cell.set(context);
            Ok(context)
        })
    }

    /// Makes this context the thread's current one again: another renderer made on this thread
    /// since (two envs rendering in one Python process) left its own context current.
    fn make_current(&self) -> Result<(), RenderError> {
        self.egl
            .make_current(self.display, self.surface, self.surface, Some(self.context))
            .map_err(|error| RenderError::NoContext(format!("eglMakeCurrent: {error}")))
    }

    /// MuJoCo needs OpenGL 1.5 and ends the process without it; ask first.
    fn check_version(&self) -> Result<(), RenderError> {
        const GL_VERSION: u32 = 0x1F02;
        let get_string = self
            .egl
            .get_proc_address("glGetString")
            .ok_or_else(|| RenderError::NoContext("no glGetString".into()))?;
        // SAFETY: glGetString's signature is `const GLubyte* (GLenum)`; a context is current.
        let version = unsafe {
            let get_string: extern "system" fn(u32) -> *const c_char =
                std::mem::transmute(get_string);
            let text = get_string(GL_VERSION);
            if text.is_null() {
                return Err(RenderError::NoContext(
                    "glGetString returned nothing".into(),
                ));
            }
            CStr::from_ptr(text).to_string_lossy().into_owned()
        };
        let mut numbers = version
            .split(|c: char| !c.is_ascii_digit())
            .filter_map(|part| part.parse::<u32>().ok());
        let (major, minor) = (numbers.next().unwrap_or(0), numbers.next().unwrap_or(0));
        if (major, minor) < (1, 5) {
            return Err(RenderError::OldOpenGl(version));
        }
        Ok(())
    }
}

/// Opens libEGL by file name, visible to MuJoCo.
fn load_egl(file_name: &str) -> Result<EglInstance, RenderError> {
    // RTLD_GLOBAL: MuJoCo's GL loader finds `eglGetProcAddress` among the process's global
    // symbols; a locally loaded libEGL would be invisible to it.
    // SAFETY: loading libEGL runs only its initialisers, which have no preconditions.
    let library = unsafe {
        libloading::os::unix::Library::open(
            Some(file_name),
            libloading::os::unix::RTLD_NOW | libloading::os::unix::RTLD_GLOBAL,
        )
    }
    .map_err(|error| RenderError::NoEgl(error.to_string()))?;
    // SAFETY: the library is libEGL; the loader checks every EGL 1.4 symbol is present.
    unsafe { EglInstance::load_required_from(library.into()) }
        .map_err(|error| RenderError::NoEgl(error.to_string()))
}

/// A display on Mesa's surfaceless platform (EGL 1.5's `eglGetPlatformDisplay`), if offered.
fn surfaceless_display(egl: &EglInstance) -> Option<egl::Display> {
    let get_platform_display = egl.get_proc_address("eglGetPlatformDisplay")?;
    // SAFETY: eglGetPlatformDisplay's signature is
    // `EGLDisplay (EGLenum platform, void* native_display, const EGLAttrib* attrib_list)`.
    unsafe {
        let get_platform_display: extern "system" fn(
            egl::Enum,
            *mut std::ffi::c_void,
            *const egl::Attrib,
        ) -> egl::EGLDisplay = std::mem::transmute(get_platform_display);
        let attributes = [egl::ATTRIB_NONE];
        let display = get_platform_display(
            PLATFORM_SURFACELESS_MESA,
            egl::DEFAULT_DISPLAY,
            attributes.as_ptr(),
        );
        (!display.is_null()).then(|| egl::Display::from_ptr(display))
    }
}

impl Drop for GlContext {
    fn drop(&mut self) {
        let _ = self.egl.make_current(self.display, None, None, None);
        if let Some(surface) = self.surface {
            let _ = self.egl.destroy_surface(self.display, surface);
        }
        let _ = self.egl.destroy_context(self.display, self.context);
        // The display is not terminated: EGL hands every thread the same one, and terminating
        // it under another renderer's context crashes Mesa.
    }
}

/// Draws one model's scenes into RGB frames of a fixed size.
pub struct Renderer {
    // The thread's shared context (never destroyed); MuJoCo's GL objects are freed in it.
    mujoco: MujocoContext,
    gl: &'static GlContext,
    width: u32,
    height: u32,
    fovy_degrees: f64,
}

/// MuJoCo's rendering state for one model: the scene (geoms to draw) and the GL resources.
struct MujocoContext {
    model: *const ffi::mjModel,
    scene: Box<ffi::mjvScene>,
    context: Box<ffi::mjrContext>,
    option: ffi::mjvOption,
    perturb: ffi::mjvPerturb,
}

impl Drop for Renderer {
    fn drop(&mut self) {
        // Runs before the fields drop: MuJoCo's GL objects must be freed in their own context,
        // whichever renderer drew last on this thread.
        let _ = self.gl.make_current();
    }
}

impl Drop for MujocoContext {
    fn drop(&mut self) {
        // SAFETY: both were made by mjv_makeScene / mjr_makeContext and are freed once, while
        // the GL context is still current (the Renderer drops this before its GlContext).
        unsafe {
            ffi::mjr_freeContext(&mut *self.context);
            ffi::mjv_freeScene(&mut *self.scene);
        }
    }
}

impl Renderer {
    /// A renderer of `width` x `height` frames for `env`'s model.
    pub fn new(env: &mut dyn Renderable, width: u32, height: u32) -> Result<Self, RenderError> {
        if !(16..=4096).contains(&width) || !(16..=4096).contains(&height) {
            return Err(RenderError::BadSize { width, height });
        }
        let gl = GlContext::for_this_thread(width, height)?;
        gl.make_current()?;
        let scene = env.scene();
        let model = scene.sim.raw_model_mut();
        // SAFETY: `model` is the live model of `scene.sim`, borrowed mutably; only its visual
        // offscreen size is written (as Gymnasium does for frames larger than the default), which
        // no physics reads. The structs are plain C data, initialised by MuJoCo's default
        // functions before use. The GL context is current (GlContext::new).
        let (mujoco, fovy_degrees) = unsafe {
            let global = &mut (*model).vis.global;
            global.offwidth = global.offwidth.max(width as i32);
            global.offheight = global.offheight.max(height as i32);
            let fovy_degrees = f64::from(global.fovy);
            let mut mujoco = MujocoContext {
                model,
                scene: Box::new(std::mem::zeroed()),
                context: Box::new(std::mem::zeroed()),
                option: std::mem::zeroed(),
                perturb: std::mem::zeroed(),
            };
            ffi::mjv_defaultScene(&mut *mujoco.scene);
            ffi::mjv_makeScene(model, &mut *mujoco.scene, MAX_GEOMS);
            ffi::mjr_defaultContext(&mut *mujoco.context);
            ffi::mjv_defaultOption(&mut mujoco.option);
            ffi::mjv_defaultPerturb(&mut mujoco.perturb);
            // Gymnasium's 150% font suits its 480-pixel frames; smaller frames get 100%.
            let font_scale = if height >= 400 {
                ffi::mjtFontScale::mjFONTSCALE_150
            } else {
                ffi::mjtFontScale::mjFONTSCALE_100
            };
            ffi::mjr_makeContext(model, &mut *mujoco.context, font_scale as i32);
            ffi::mjr_setBuffer(
                ffi::mjtFramebuffer::mjFB_OFFSCREEN as i32,
                &mut *mujoco.context,
            );
            (mujoco, fovy_degrees)
        };
        if mujoco.context.currentBuffer != ffi::mjtFramebuffer::mjFB_OFFSCREEN as i32
            || mujoco.context.offWidth < width as i32
            || mujoco.context.offHeight < height as i32
        {
            return Err(RenderError::Framebuffer { width, height });
        }
        Ok(Self {
            mujoco,
            gl,
            width,
            height,
            fovy_degrees,
        })
    }

    /// The frame size this renderer draws.
    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// The model's vertical field of view (`visual/global/fovy`), for [`FreeCamera::project`].
    pub fn fovy_degrees(&self) -> f64 {
        self.fovy_degrees
    }

    /// Draws `env`'s current state; `caption` lines go in the top-left corner (MuJoCo's
    /// overlay: dark box, white text).
    pub fn render(
        &mut self,
        env: &mut dyn Renderable,
        caption: &str,
    ) -> Result<Frame, RenderError> {
        // MuJoCo's GL objects live in this renderer's context, which need not be current.
        self.gl.make_current()?;
        let camera_view = env.camera();
        let scene = env.scene();
        if !std::ptr::eq(scene.sim.raw_model_mut().cast_const(), self.mujoco.model) {
            return Err(RenderError::OtherModel);
        }
        let (model, data) = (scene.sim.raw_model_mut(), scene.sim.raw_data_mut());
        let viewport = ffi::mjrRect {
            left: 0,
            bottom: 0,
            width: self.width as i32,
            height: self.height as i32,
        };
        let caption = CString::new(caption.replace('\0', " ")).unwrap_or_default();
        let mut rgb = vec![0u8; 3 * self.width as usize * self.height as usize];
        let mujoco = &mut self.mujoco;
        // SAFETY: model and data are the live pair of the borrowed sim and the model this
        // context was made for (checked above); the scene, options and context were initialised
        // in `new`; the GL context is current on this thread (module invariant); `rgb` holds
        // 3 x width x height bytes, the viewport's size, which fits the offscreen buffer.
        unsafe {
            // The shared GL context may have another renderer's framebuffer bound.
            ffi::mjr_setBuffer(
                ffi::mjtFramebuffer::mjFB_OFFSCREEN as i32,
                &mut *mujoco.context,
            );
            let mut camera: ffi::mjvCamera = std::mem::zeroed();
            ffi::mjv_defaultCamera(&mut camera);
            camera.type_ = ffi::mjtCamera::mjCAMERA_FREE as i32;
            camera.fixedcamid = -1;
            camera.lookat = camera_view.lookat;
            camera.distance = camera_view.distance;
            camera.azimuth = camera_view.azimuth;
            camera.elevation = camera_view.elevation;
            ffi::mjv_updateScene(
                model,
                data,
                &mujoco.option,
                &mujoco.perturb,
                &mut camera,
                ffi::mjtCatBit::mjCAT_ALL as i32,
                &mut *mujoco.scene,
            );
            if let Some((site, position)) = scene.goal_marker {
                let geoms =
                    std::slice::from_raw_parts_mut(mujoco.scene.geoms, mujoco.scene.ngeom as usize);
                for geom in geoms.iter_mut().filter(|geom| {
                    geom.objtype == ffi::mjtObj::mjOBJ_SITE as i32 && geom.objid == site as i32
                }) {
                    geom.pos = position.map(|value| value as f32);
                }
            }
            ffi::mjr_render(viewport, &mut *mujoco.scene, &*mujoco.context);
            if caption
                .as_bytes()
                .iter()
                .any(|byte| !byte.is_ascii_whitespace())
            {
                ffi::mjr_overlay(
                    ffi::mjtFont::mjFONT_NORMAL as i32,
                    ffi::mjtGridPos::mjGRID_TOPLEFT as i32,
                    viewport,
                    caption.as_ptr(),
                    std::ptr::null(),
                    &*mujoco.context,
                );
            }
            ffi::mjr_readPixels(
                rgb.as_mut_ptr(),
                std::ptr::null_mut(),
                viewport,
                &*mujoco.context,
            );
        }
        // OpenGL's rows run from the bottom.
        let row_bytes = 3 * self.width as usize;
        let rgb = rgb
            .chunks_exact(row_bytes)
            .rev()
            .flatten()
            .copied()
            .collect();
        Ok(Frame {
            width: self.width,
            height: self.height,
            rgb,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_egl_is_an_error_naming_the_library_and_the_fix() {
        let error = load_egl("libEGL-that-is-not-installed.so.1").err().unwrap();
        let message = error.to_string();
        assert!(matches!(error, RenderError::NoEgl(_)), "{message}");
        assert!(message.contains("libEGL.so.1"), "{message}");
        assert!(
            message.contains(&format!("apt-get install {RENDER_PACKAGES}")),
            "{message}"
        );
    }

    #[test]
    fn projection_follows_mujoco_camera_conventions() {
        let camera = FreeCamera {
            lookat: [1.0, 2.0, 3.0],
            distance: 2.0,
            azimuth: 90.0,
            elevation: -45.0,
        };
        let centre = camera.project([1.0, 2.0, 3.0], 200, 100, 45.0).unwrap();
        assert!((centre.0 - 100.0).abs() < 1e-9 && (centre.1 - 50.0).abs() < 1e-9);
        // Azimuth 90 looks along +y, so +x is to the right (y up, z towards the viewer).
        let right = camera.project([1.1, 2.0, 3.0], 200, 100, 45.0).unwrap();
        assert!(right.0 > 100.0 && (right.1 - 50.0).abs() < 1e-9);
        let above = camera.project([1.0, 2.0, 3.1], 200, 100, 45.0).unwrap();
        assert!(above.1 < 50.0, "higher points are nearer the top");
        assert_eq!(
            camera.project([1.0, 0.0, 5.0], 200, 100, 45.0),
            None,
            "behind the camera"
        );
    }
}
