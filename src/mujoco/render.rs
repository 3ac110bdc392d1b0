//! Headless rendering through OSMesa: no display, no X, no GPU.
//!
//! OSMesa is loaded (`dlopen`) by the first renderer of the process, not
//! linked (`ffi::osmesa`): a process that never renders maps neither it nor
//! LLVM. An OSMesa context is made current on a caller-owned 1x1 RGBA
//! buffer, MuJoCo renders into its own offscreen framebuffer
//! (`mjFB_OFFSCREEN`) made the picture's size (the model's `<visual><global
//! offwidth offheight>` is the largest allowed; llvmpipe's memory grows with
//! the buffer and with `<quality offsamples>`), and `mjr_readPixels` copies
//! the picture out (rows bottom-up, flipped here).
//!
//! Memory (Mesa 22.3 llvmpipe, 640x480, 4x MSAA): a renderer costs ~110 MB
//! of peak RSS, about 65 MB of it LLVM's and OSMesa's code pages (clean,
//! file-backed) and the rest llvmpipe's context, buffers and JIT'd shaders.
//! Every scene geom is a draw llvmpipe keeps state for (~25 KB), so the
//! reference path is simplified before it is drawn.
//!
//! The hydraulic cylinders are spatial tendons in the model; the renderer
//! draws each as a barrel (from the barrel pin) and a rod (from the rod pin)
//! with extra scene geoms, which is what a person expects to see.
//!
//! An OSMesa context is current per thread (`OSMesaMakeCurrent` binds it to
//! the calling thread), so a [`Renderer`] is `!Send` and makes its context
//! current before every GL call, in `render` and in `Drop`. The
//! [`RenderWorker`] owns a renderer on its own thread: the step loop hands it
//! a [`Pose`] and carries on while the picture is made.

use super::error::guarded;
use super::{ffi, Data, MjError, Model, ObjKind, Pose};
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::Instant;

/// How to draw one cylinder: two sites (the pins) and its sizes [m].
#[derive(Debug, Clone)]
pub struct CylinderGlyph {
    pub barrel_site: usize,
    pub rod_site: usize,
    pub barrel_radius: f64,
    pub rod_radius: f64,
    /// Barrel length from the barrel pin [m].
    pub barrel_length: f64,
    /// Rod length from the rod pin [m].
    pub rod_length: f64,
}

/// A box drawn into the picture: centre and full edge lengths [m],
/// axis-aligned in its frame, and its colour.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OverlayBox {
    pub center_m: [f64; 3],
    pub size_m: [f64; 3],
    pub rgba: [f32; 4],
    /// Left out when it lies on the camera's side of the plane
    /// `y = Overlay::cutaway_y_m` (a cutaway: the soil between the camera
    /// and the cut would hide the cut).
    pub cutaway: bool,
}

/// What a picture shows besides the model: the soil bed and its cut
/// (world boxes), the payload (a box in the frame of the body named
/// `payload`, moving with the bucket) and the reference tip path (a chain
/// of capsules through world points). All optional; the default draws
/// nothing extra.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overlay {
    /// Boxes in `world`.
    pub world_boxes: Vec<OverlayBox>,
    /// The cutaway plane's y [m] (the centre of the cut band).
    pub cutaway_y_m: f64,
    /// The payload's box in the `payload` body frame.
    pub payload: Option<OverlayBox>,
    /// Reference tip path [m] in world, its colour and tube radius [m].
    pub path_m: Vec<[f64; 3]>,
    pub path_rgba: [f32; 4],
    pub path_radius_m: f64,
}

/// Most capsules the path is drawn with (it is thinned to fit): the
/// scene's 2000 geoms hold the model, the cylinders, the soil and these.
pub const MAX_PATH_SEGMENTS: usize = 400;
/// Side of OSMesa's own framebuffer [px]: nothing is drawn into it (MuJoCo
/// renders into its offscreen buffer), so it is as small as it can be.
const WINDOW_PX: i32 = 1;
/// Width of the reference path's lines in the snapshots [px].
const PATH_LINE_WIDTH_PX: f64 = 3.0;

/// An RGB picture, rows top-down.
#[derive(Debug, Clone)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

impl Image {
    /// Encode as PNG (8-bit RGB).
    pub fn encode_png(&self) -> Result<Vec<u8>, MjError> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width, self.height);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut w = enc
                .write_header()
                .map_err(|e| MjError::Render(format!("PNG header: {e}")))?;
            w.write_image_data(&self.rgb)
                .map_err(|e| MjError::Render(format!("PNG data: {e}")))?;
        }
        Ok(out)
    }

    /// Standard deviation of all channel values: ~0 for a blank picture.
    pub fn pixel_spread(&self) -> f64 {
        let n = self.rgb.len().max(1) as f64;
        let mean = self.rgb.iter().map(|&v| v as f64).sum::<f64>() / n;
        (self
            .rgb
            .iter()
            .map(|&v| (v as f64 - mean).powi(2))
            .sum::<f64>()
            / n)
            .sqrt()
    }
}

/// An offscreen renderer bound to one model, on the thread that made it.
pub struct Renderer<'m> {
    model: &'m Model,
    width: u32,
    height: u32,
    gl: &'static ffi::OsMesa,
    ctx: ffi::OSMesaContext,
    // OSMesa's default framebuffer (WINDOW_PX square); MuJoCo draws into
    // its own offscreen framebuffer.
    _buffer: Vec<u8>,
    scene: Box<ffi::mjvScene>,
    context: Box<ffi::mjrContext>,
    option: Box<ffi::mjvOption>,
    camera: Box<ffi::mjvCamera>,
}

impl<'m> Renderer<'m> {
    /// Make a renderer of `width` x `height` pixels. The size must fit the
    /// model's offscreen buffer.
    pub fn new(model: &'m Model, width: u32, height: u32) -> Result<Self, MjError> {
        let (ow, oh) = model.offscreen_size();
        if width == 0 || height == 0 || width > ow || height > oh {
            return Err(MjError::Render(format!(
                "image size {width}x{height} must be between 1x1 and the model's offscreen buffer {ow}x{oh} \
                 (<visual><global offwidth offheight> in the MJCF)"
            )));
        }
        // Loaded on the first renderer of the process (not at start).
        let gl = ffi::osmesa().map_err(MjError::Render)?;
        let mut buffer = vec![0u8; (WINDOW_PX * WINDOW_PX * 4) as usize];
        // SAFETY: plain OSMesa calls; the buffer outlives the context (both
        // owned by self, the context destroyed first in Drop).
        let ctx =
            unsafe { (gl.CreateContextExt)(ffi::OSMESA_RGBA, 24, 8, 0, std::ptr::null_mut()) };
        if ctx.is_null() {
            return Err(MjError::Render(format!(
                "OSMesaCreateContextExt failed ({} is loaded but made no context)",
                ffi::OSMESA_LIBRARY
            )));
        }
        // SAFETY: valid context and buffer of WINDOW_PX^2 RGBA bytes.
        let ok = unsafe {
            (gl.MakeCurrent)(
                ctx,
                buffer.as_mut_ptr().cast(),
                ffi::GL_UNSIGNED_BYTE,
                WINDOW_PX,
                WINDOW_PX,
            )
        };
        if ok == 0 {
            // SAFETY: context made above.
            unsafe { (gl.DestroyContext)(ctx) };
            return Err(MjError::Render("OSMesaMakeCurrent failed".into()));
        }
        let mut scene: Box<ffi::mjvScene> = Box::default();
        let mut context: Box<ffi::mjrContext> = Box::default();
        let mut option: Box<ffi::mjvOption> = Box::default();
        let mut camera: Box<ffi::mjvCamera> = Box::default();
        let made = guarded(|| {
            // SAFETY: default-initialised MuJoCo structs, valid model, a
            // current GL context on this thread.
            unsafe {
                ffi::mjv_defaultScene(&mut *scene);
                ffi::mjr_defaultContext(&mut *context);
                ffi::mjv_defaultOption(&mut *option);
                ffi::mjv_defaultCamera(&mut *camera);
                ffi::mjv_makeScene(model.as_ptr(), &mut *scene, 2000);
                // MuJoCo sizes its offscreen buffer from the model's
                // offwidth/offheight; llvmpipe's memory grows with it (and
                // with offsamples), so the buffer is made the picture's
                // size: a bitwise copy of the mjModel struct (arrays
                // shared, read only by mjr_makeContext, never freed) with
                // that size. The model's offwidth/offheight stay the
                // largest picture allowed.
                let mut sized: ffi::mjModel = std::ptr::read(model.as_ptr());
                sized.vis.global.offwidth = width as i32;
                sized.vis.global.offheight = height as i32;
                ffi::mjr_makeContext(&sized, &mut *context, ffi::mjFONTSCALE_150 as i32);
                ffi::mjr_setBuffer(ffi::mjFB_OFFSCREEN as i32, &mut *context);
            }
        });
        let renderer = Renderer {
            model,
            width,
            height,
            gl,
            ctx,
            _buffer: buffer,
            scene,
            context,
            option,
            camera,
        };
        made?;
        if renderer.context.currentBuffer != ffi::mjFB_OFFSCREEN as i32 {
            return Err(MjError::Render(
                "MuJoCo could not use its offscreen framebuffer".into(),
            ));
        }
        Ok(renderer)
    }

    /// Render the current state of `data` from the named fixed camera (or a
    /// free camera framing the model when `camera` is None), drawing the
    /// cylinders as barrel and rod.
    pub fn render(
        &mut self,
        data: &mut Data<'_>,
        camera: Option<&str>,
        cylinders: &[CylinderGlyph],
    ) -> Result<Image, MjError> {
        self.render_with(data, camera, cylinders, &Overlay::default())
    }

    /// As [`Renderer::render`], with the `overlay` drawn too (soil, cut,
    /// payload, reference path): geoms appended to the scene after
    /// `mjv_updateScene`, as the cylinders are.
    pub fn render_with(
        &mut self,
        data: &mut Data<'_>,
        camera: Option<&str>,
        cylinders: &[CylinderGlyph],
        overlay: &Overlay,
    ) -> Result<Image, MjError> {
        // The scene is built from this renderer's model and the data's
        // arrays: refuse a data whose model has other sizes.
        self.model
            .check_same_layout(data.model())
            .map_err(|e| MjError::Render(format!("the data belongs to another model ({e})")))?;
        let nsite = self.model.nsite();
        for c in cylinders {
            for site in [c.barrel_site, c.rod_site] {
                super::error::check_id("site", site, nsite)?;
            }
        }
        let m = self.model.as_ptr();
        match camera {
            Some(name) => {
                let id = self.model.id(ObjKind::Camera, name)?;
                self.camera.type_ = ffi::mjCAMERA_FIXED as i32;
                self.camera.fixedcamid = id as i32;
            }
            // SAFETY: valid model and camera struct.
            None => unsafe { ffi::mjv_defaultFreeCamera(m, &mut *self.camera) },
        }
        // The tendon line is replaced by the barrel and rod glyphs.
        self.option.flags[ffi::mjVIS_TENDON as usize] = if cylinders.is_empty() { 1 } else { 0 };
        let viewport = ffi::mjrRect {
            left: 0,
            bottom: 0,
            width: self.width as i32,
            height: self.height as i32,
        };
        let mut rgb = vec![0u8; (self.width * self.height * 3) as usize];
        let site_xpos: Vec<[f64; 3]> = data.site_xpos().to_vec();
        // The payload box's world pose from the payload body's.
        let payload = match (&overlay.payload, self.model.id(ObjKind::Body, "payload")) {
            (Some(b), Ok(id)) => {
                let (p, r) = (data.xpos()[id], quat_to_mat(data.xquat()[id]));
                let c = b.center_m;
                let mut w = p;
                for (i, wi) in w.iter_mut().enumerate() {
                    *wi += r[3 * i] * c[0] + r[3 * i + 1] * c[1] + r[3 * i + 2] * c[2];
                }
                Some((w, r, *b))
            }
            _ => None,
        };
        let path = thinned(
            &simplified(&overlay.path_m, PATH_TOLERANCE_M),
            MAX_PATH_SEGMENTS,
        );
        let d = data.as_ptr();
        let (scene, context, option, cam) = (
            &mut *self.scene,
            &mut *self.context,
            &mut *self.option,
            &mut *self.camera,
        );
        guarded(|| {
            // SAFETY: the context is current on this thread; structs were
            // made for this model; rgb holds width*height*3 bytes.
            unsafe {
                (self.gl.MakeCurrent)(
                    self.ctx,
                    self._buffer.as_mut_ptr().cast(),
                    ffi::GL_UNSIGNED_BYTE,
                    WINDOW_PX,
                    WINDOW_PX,
                );
                ffi::mjv_updateScene(
                    m,
                    d,
                    option,
                    std::ptr::null(),
                    cam,
                    ffi::mjCAT_ALL as i32,
                    scene,
                );
                for c in cylinders {
                    add_cylinder(scene, &site_xpos[c.barrel_site], &site_xpos[c.rod_site], c);
                }
                const IDENTITY: [f64; 9] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
                // The soil bed replaces the floor planes (the cut lies
                // below the floor, which would hide it).
                if !overlay.world_boxes.is_empty() {
                    remove_planes(scene);
                }
                // mjv_updateScene put the eye in camera[0] (world, f32).
                let eye_side = (f64::from(scene.camera[0].pos[1]) - overlay.cutaway_y_m).signum();
                for b in &overlay.world_boxes {
                    if b.cutaway && (b.center_m[1] - overlay.cutaway_y_m).signum() == eye_side {
                        continue;
                    }
                    add_box(scene, b.center_m, IDENTITY, b.size_m, b.rgba);
                }
                if let Some((pos, mat, b)) = payload {
                    add_box(scene, pos, mat, b.size_m, b.rgba);
                }
                // The path as GL lines (width in pixels), not capsules:
                // 400 capsules cost llvmpipe ~60 MB of binned triangles at
                // the 1280x960x2 offscreen buffer (263 against 169 MB peak).
                for w in path.windows(2) {
                    add_connector(
                        scene,
                        ffi::mjGEOM_LINE as i32,
                        w[0],
                        w[1],
                        PATH_LINE_WIDTH_PX,
                        overlay.path_rgba,
                    );
                }
                ffi::mjr_render(viewport, scene, context);
                ffi::mjr_readPixels(rgb.as_mut_ptr(), std::ptr::null_mut(), viewport, context);
            }
        })?;
        // Flip rows: OpenGL reads bottom-up.
        let row = (self.width * 3) as usize;
        let mut flipped = vec![0u8; rgb.len()];
        for (y, chunk) in rgb.chunks_exact(row).enumerate() {
            let dst = (self.height as usize - 1 - y) * row;
            flipped[dst..dst + row].copy_from_slice(chunk);
        }
        Ok(Image {
            width: self.width,
            height: self.height,
            rgb: flipped,
        })
    }
}

/// Append a barrel and a rod geom to the scene (if it has room).
///
/// # Safety
/// `scene` must have been made by `mjv_makeScene`.
unsafe fn add_cylinder(scene: &mut ffi::mjvScene, a: &[f64; 3], b: &[f64; 3], c: &CylinderGlyph) {
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if len < 1e-9 {
        return;
    }
    let u = [d[0] / len, d[1] / len, d[2] / len];
    let barrel_end = [
        a[0] + u[0] * c.barrel_length.min(len),
        a[1] + u[1] * c.barrel_length.min(len),
        a[2] + u[2] * c.barrel_length.min(len),
    ];
    let rod_end = [
        b[0] - u[0] * c.rod_length.min(len),
        b[1] - u[1] * c.rod_length.min(len),
        b[2] - u[2] * c.rod_length.min(len),
    ];
    // (from, to, radius [m], colour)
    type Part = ([f64; 3], [f64; 3], f64, [f32; 4]);
    let parts: [Part; 2] = [
        (*a, barrel_end, c.barrel_radius, [0.85, 0.62, 0.05, 1.0]),
        (rod_end, *b, c.rod_radius, [0.82, 0.84, 0.86, 1.0]),
    ];
    for (p0, p1, radius, rgba) in parts {
        if scene.ngeom >= scene.maxgeom {
            return;
        }
        let g = scene.geoms.add(scene.ngeom as usize);
        let size = [radius, radius, radius];
        let pos = [0.0; 3];
        let mat = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        ffi::mjv_initGeom(
            g,
            ffi::mjGEOM_CYLINDER as i32,
            size.as_ptr(),
            pos.as_ptr(),
            mat.as_ptr(),
            rgba.as_ptr(),
        );
        ffi::mjv_makeConnector(
            g,
            ffi::mjGEOM_CYLINDER as i32,
            radius,
            p0[0],
            p0[1],
            p0[2],
            p1[0],
            p1[1],
            p1[2],
        );
        (*g).category = ffi::mjCAT_DECOR as i32;
        scene.ngeom += 1;
    }
}

/// Rotation matrix (row-major) of a unit quaternion (w, x, y, z).
fn quat_to_mat([w, x, y, z]: [f64; 4]) -> [f64; 9] {
    [
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    ]
}

/// How far the drawn reference path may leave the sampled one [m]: under a
/// pixel of the largest picture (1280 px over the overview camera's ~10 m
/// at the machine: ~8 mm a pixel).
const PATH_TOLERANCE_M: f64 = 0.002;

/// `points` with every point dropped that lies within `tol_m` of the chord
/// between the points kept around it (Douglas-Peucker): first and last
/// kept, no point of the input farther than `tol_m` from the result. Each
/// segment is a geom, and llvmpipe stores every geom's draw and state for
/// the frame (~25 KB each): a straight stretch of the path needs one.
fn simplified(points: &[[f64; 3]], tol_m: f64) -> Vec<[f64; 3]> {
    if points.len() <= 2 {
        return points.to_vec();
    }
    let mut keep = vec![false; points.len()];
    keep[0] = true;
    keep[points.len() - 1] = true;
    let mut spans = vec![(0, points.len() - 1)];
    while let Some((a, b)) = spans.pop() {
        let (mut far, mut far_d) = (a, 0.0);
        for (i, p) in points.iter().enumerate().take(b).skip(a + 1) {
            let d = distance_to_segment(*p, points[a], points[b]);
            if d > far_d {
                (far, far_d) = (i, d);
            }
        }
        if far_d > tol_m {
            keep[far] = true;
            spans.push((a, far));
            spans.push((far, b));
        }
    }
    points
        .iter()
        .zip(keep)
        .filter_map(|(p, k)| k.then_some(*p))
        .collect()
}

/// Distance from `p` to the segment `a`-`b` [m].
fn distance_to_segment(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> f64 {
    use nalgebra::Vector3;
    let (ab, ap) = (
        Vector3::from(b) - Vector3::from(a),
        Vector3::from(p) - Vector3::from(a),
    );
    let len2 = ab.norm_squared();
    let t = if len2 > 0.0 {
        (ap.dot(&ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (ap - ab * t).norm()
}

/// At most `max_segments + 1` of `points`, evenly spread, first and last kept.
fn thinned(points: &[[f64; 3]], max_segments: usize) -> Vec<[f64; 3]> {
    if points.len() <= max_segments + 1 || max_segments == 0 {
        return points.to_vec();
    }
    let n = points.len() - 1;
    (0..=max_segments)
        .map(|k| points[k * n / max_segments])
        .collect()
}

/// Drop the model's plane geoms from the scene (order of the rest kept).
///
/// # Safety
/// `scene` must have been made by `mjv_makeScene` and updated.
unsafe fn remove_planes(scene: &mut ffi::mjvScene) {
    let n = scene.ngeom as usize;
    let geoms = std::slice::from_raw_parts_mut(scene.geoms, n);
    let mut kept = 0;
    for i in 0..n {
        let is_plane = geoms[i].type_ == ffi::mjGEOM_PLANE as i32
            && geoms[i].objtype == ffi::mjOBJ_GEOM as i32;
        if !is_plane {
            geoms.swap(kept, i);
            kept += 1;
        }
    }
    scene.ngeom = kept as i32;
}

/// Append a box geom (`size_m` full edge lengths, rotation `mat` row-major)
/// if the scene has room and the box is not degenerate.
///
/// # Safety
/// `scene` must have been made by `mjv_makeScene`.
unsafe fn add_box(
    scene: &mut ffi::mjvScene,
    pos: [f64; 3],
    mat: [f64; 9],
    size_m: [f64; 3],
    rgba: [f32; 4],
) {
    if scene.ngeom >= scene.maxgeom || !size_m.iter().all(|s| *s > 0.0 && s.is_finite()) {
        return;
    }
    let g = scene.geoms.add(scene.ngeom as usize);
    let half = size_m.map(|s| 0.5 * s);
    ffi::mjv_initGeom(
        g,
        ffi::mjGEOM_BOX as i32,
        half.as_ptr(),
        pos.as_ptr(),
        mat.as_ptr(),
        rgba.as_ptr(),
    );
    (*g).category = ffi::mjCAT_DECOR as i32;
    scene.ngeom += 1;
}

/// Append a connector geom (capsule or cylinder) from `a` to `b`.
///
/// # Safety
/// `scene` must have been made by `mjv_makeScene`.
unsafe fn add_connector(
    scene: &mut ffi::mjvScene,
    kind: i32,
    a: [f64; 3],
    b: [f64; 3],
    radius: f64,
    rgba: [f32; 4],
) {
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    if scene.ngeom >= scene.maxgeom || (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) < 1e-12 {
        return;
    }
    let g = scene.geoms.add(scene.ngeom as usize);
    let size = [radius; 3];
    let pos = [0.0; 3];
    let mat = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    ffi::mjv_initGeom(
        g,
        kind,
        size.as_ptr(),
        pos.as_ptr(),
        mat.as_ptr(),
        rgba.as_ptr(),
    );
    ffi::mjv_makeConnector(g, kind, radius, a[0], a[1], a[2], b[0], b[1], b[2]);
    (*g).category = ffi::mjCAT_DECOR as i32;
    scene.ngeom += 1;
}

impl Drop for Renderer<'_> {
    fn drop(&mut self) {
        // SAFETY: made in new(), freed once. mjr_freeContext deletes GL
        // objects (textures, FBOs, lists), which needs this renderer's
        // context current on this thread (another renderer may have been
        // made current since); then the scene (plain memory), then the
        // context itself.
        unsafe {
            (self.gl.MakeCurrent)(
                self.ctx,
                self._buffer.as_mut_ptr().cast(),
                ffi::GL_UNSIGNED_BYTE,
                WINDOW_PX,
                WINDOW_PX,
            );
            ffi::mjr_freeContext(&mut *self.context);
            ffi::mjv_freeScene(&mut *self.scene);
            (self.gl.DestroyContext)(self.ctx);
        }
    }
}

// ---------------------------------------------------------------------------
// Render worker

/// What a [`RenderWorker`] draws: the full model's MJCF (the pictures show
/// every visual geom, whichever model the physics steps), the picture size,
/// the camera and the cylinder glyphs (site ids of that model).
#[derive(Debug, Clone)]
pub struct RenderSpec {
    pub mjcf: PathBuf,
    pub width: u32,
    pub height: u32,
    /// Fixed camera name, or None for a free camera framing the model.
    pub camera: Option<String>,
    pub cylinders: Vec<CylinderGlyph>,
}

/// One picture from the worker: the simulated time of its pose, the PNG or
/// why it failed, and the wall time it took [s].
#[derive(Debug)]
pub struct Frame {
    pub time: f64,
    pub png: Result<Vec<u8>, MjError>,
    pub render_s: f64,
}

/// What the worker did, collected by [`RenderWorker::finish`].
#[derive(Debug, Default)]
pub struct RenderTotals {
    /// Model load and GL context creation on the worker [s] (once).
    pub setup_s: f64,
    /// Sum of the frames' render and PNG time [s].
    pub render_s: f64,
    pub frames: usize,
}

/// Renders snapshots on its own thread from copies of the state, so the
/// step loop never waits for GL. The worker loads the full model and makes
/// its OSMesa context at once (while the simulation starts), then renders
/// each submitted [`Pose`] in order.
pub struct RenderWorker {
    poses: Option<mpsc::Sender<(Pose, Overlay)>>,
    frames: mpsc::Receiver<Frame>,
    handle: Option<std::thread::JoinHandle<f64>>,
    done: Vec<Frame>,
}

impl RenderWorker {
    /// Start the worker thread. Errors of the model or the context arrive
    /// as failed frames (so the caller's run goes on and can log them).
    pub fn spawn(spec: RenderSpec) -> Result<RenderWorker, MjError> {
        let (pose_tx, pose_rx) = mpsc::channel::<(Pose, Overlay)>();
        let (frame_tx, frame_rx) = mpsc::channel::<Frame>();
        let handle = std::thread::Builder::new()
            .name("imstwin-render".into())
            .spawn(move || worker_main(spec, pose_rx, frame_tx))
            .map_err(|e| MjError::Render(format!("cannot start the render thread: {e}")))?;
        Ok(RenderWorker {
            poses: Some(pose_tx),
            frames: frame_rx,
            handle: Some(handle),
            done: Vec::new(),
        })
    }

    /// Queue a picture of `pose` (returns at once).
    pub fn submit(&self, pose: Pose) -> Result<(), MjError> {
        self.submit_with(pose, Overlay::default())
    }

    /// Queue a picture of `pose` with `overlay` drawn (returns at once).
    pub fn submit_with(&self, pose: Pose, overlay: Overlay) -> Result<(), MjError> {
        self.poses
            .as_ref()
            .and_then(|tx| tx.send((pose, overlay)).ok())
            .ok_or_else(|| MjError::Render("the render thread has stopped".into()))
    }

    /// Frames finished so far (without waiting), in submission order.
    pub fn ready(&mut self) -> Vec<Frame> {
        self.done.extend(self.frames.try_iter());
        std::mem::take(&mut self.done)
    }

    /// Wait for every queued picture; returns the frames not yet taken with
    /// [`RenderWorker::ready`] and the totals.
    pub fn finish(mut self) -> Result<(Vec<Frame>, RenderTotals), MjError> {
        self.poses = None; // closes the queue: the worker ends after it
        let setup_s = match self.handle.take().map(|h| h.join()) {
            Some(Ok(s)) => s,
            Some(Err(_)) => return Err(MjError::Render("the render thread panicked".into())),
            None => 0.0,
        };
        let mut frames = std::mem::take(&mut self.done);
        frames.extend(self.frames.try_iter());
        let totals = RenderTotals {
            setup_s,
            render_s: frames.iter().map(|f| f.render_s).sum(),
            frames: frames.len(),
        };
        Ok((frames, totals))
    }
}

impl Drop for RenderWorker {
    fn drop(&mut self) {
        self.poses = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// The worker thread: load, make the context (current on this thread
/// only), render each pose; returns the setup time [s].
fn worker_main(
    spec: RenderSpec,
    poses: mpsc::Receiver<(Pose, Overlay)>,
    frames: mpsc::Sender<Frame>,
) -> f64 {
    let t0 = Instant::now();
    let model = Model::load(&spec.mjcf);
    let setup = model.as_ref().map_err(clone_err).and_then(|m| {
        let renderer = Renderer::new(m, spec.width, spec.height)?;
        let data = Data::new(m)?;
        Ok((renderer, data))
    });
    let setup_s = t0.elapsed().as_secs_f64();
    let mut setup = setup;
    for (pose, overlay) in poses {
        let t1 = Instant::now();
        let png = match &mut setup {
            Err(e) => Err(MjError::Render(format!("render worker setup failed: {e}"))),
            Ok((renderer, data)) => data
                .set_pose(&pose)
                .and_then(|_| data.forward())
                .and_then(|_| {
                    renderer.render_with(data, spec.camera.as_deref(), &spec.cylinders, &overlay)
                })
                .and_then(|img| img.encode_png()),
        };
        let frame = Frame {
            time: pose.time,
            png,
            render_s: t1.elapsed().as_secs_f64(),
        };
        if frames.send(frame).is_err() {
            break;
        }
    }
    // The queue is closed: free the GL context now (not when the caller
    // gets round to it) and give the freed pages back to the system.
    drop(setup);
    drop(model);
    ffi::release_freed_heap();
    setup_s
}

fn clone_err(e: &MjError) -> MjError {
    MjError::Render(e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_simplified_path_stays_within_tolerance_and_drops_straight_stretches() {
        // A straight run of 500 points, then a quarter circle of 500.
        let mut pts: Vec<[f64; 3]> = (0..500).map(|i| [i as f64 * 0.002, 0.0, 1.0]).collect();
        let (cx, r) = (pts[499][0], 0.5);
        pts.extend((1..=500).map(|i| {
            let a = i as f64 / 500.0 * std::f64::consts::FRAC_PI_2;
            [cx + r * a.sin(), 0.0, 1.0 + r - r * a.cos()]
        }));
        let tol = 0.002;
        let s = simplified(&pts, tol);
        assert_eq!(s.first(), pts.first());
        assert_eq!(s.last(), pts.last());
        // The straight run is one segment; the arc needs a handful.
        let straight = s.iter().filter(|p| p[2] == 1.0).count();
        assert!(straight <= 2, "{straight} points kept on the straight run");
        assert!(s.len() > 5 && s.len() < 40, "{} points kept", s.len());
        // No input point farther than tol from the drawn polyline.
        for p in &pts {
            let d = s
                .windows(2)
                .map(|w| distance_to_segment(*p, w[0], w[1]))
                .fold(f64::INFINITY, f64::min);
            assert!(d <= tol + 1e-12, "{p:?} is {d} m off the simplified path");
        }
    }
}
