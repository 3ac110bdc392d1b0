//! Headless rendering through OSMesa: no display, no X, no GPU.
//!
//! An OSMesa context is made current on a caller-owned RGBA buffer, MuJoCo
//! renders into its own offscreen framebuffer (`mjFB_OFFSCREEN`, sized by the
//! model's `<visual><global offwidth offheight>`), and `mjr_readPixels`
//! copies the picture out (rows bottom-up, flipped here).
//!
//! The hydraulic cylinders are spatial tendons in the model; the renderer
//! draws each as a barrel (from the barrel pin) and a rod (from the rod pin)
//! with extra scene geoms, which is what a person expects to see.

use super::{ffi, Data, MjError, Model, ObjKind};
use std::path::Path;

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

    /// Encode as PNG and write it to `path`.
    pub fn write_png(&self, path: &Path) -> Result<(), MjError> {
        let bytes = self.encode_png()?;
        std::fs::write(path, bytes)
            .map_err(|e| MjError::Render(format!("cannot write {}: {e}", path.display())))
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
    ctx: ffi::OSMesaContext,
    // OSMesa's default framebuffer; MuJoCo draws into its own FBO.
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
        let mut buffer = vec![0u8; (width * height * 4) as usize];
        // SAFETY: plain OSMesa calls; the buffer outlives the context (both
        // owned by self, the context destroyed first in Drop).
        let ctx = unsafe {
            ffi::OSMesaCreateContextExt(ffi::OSMESA_RGBA, 24, 8, 0, std::ptr::null_mut())
        };
        if ctx.is_null() {
            return Err(MjError::Render(
                "OSMesaCreateContextExt failed (is libosmesa6 installed?)".into(),
            ));
        }
        // SAFETY: valid context and buffer of width*height RGBA bytes.
        let ok = unsafe {
            ffi::OSMesaMakeCurrent(
                ctx,
                buffer.as_mut_ptr().cast(),
                ffi::GL_UNSIGNED_BYTE,
                width as i32,
                height as i32,
            )
        };
        if ok == 0 {
            // SAFETY: context made above.
            unsafe { ffi::OSMesaDestroyContext(ctx) };
            return Err(MjError::Render("OSMesaMakeCurrent failed".into()));
        }
        let mut scene: Box<ffi::mjvScene> = Box::default();
        let mut context: Box<ffi::mjrContext> = Box::default();
        let mut option: Box<ffi::mjvOption> = Box::default();
        let mut camera: Box<ffi::mjvCamera> = Box::default();
        let made = super::guarded(|| {
            // SAFETY: default-initialised MuJoCo structs, valid model, a
            // current GL context on this thread.
            unsafe {
                ffi::mjv_defaultScene(&mut *scene);
                ffi::mjr_defaultContext(&mut *context);
                ffi::mjv_defaultOption(&mut *option);
                ffi::mjv_defaultCamera(&mut *camera);
                ffi::mjv_makeScene(model.as_ptr(), &mut *scene, 2000);
                ffi::mjr_makeContext(model.as_ptr(), &mut *context, ffi::mjFONTSCALE_150 as i32);
                ffi::mjr_setBuffer(ffi::mjFB_OFFSCREEN as i32, &mut *context);
            }
        });
        let renderer = Renderer {
            model,
            width,
            height,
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
        let d = data.as_ptr();
        let (scene, context, option, cam) = (
            &mut *self.scene,
            &mut *self.context,
            &mut *self.option,
            &mut *self.camera,
        );
        super::guarded(|| {
            // SAFETY: the context is current on this thread; structs were
            // made for this model; rgb holds width*height*3 bytes.
            unsafe {
                ffi::OSMesaMakeCurrent(
                    self.ctx,
                    self._buffer.as_mut_ptr().cast(),
                    ffi::GL_UNSIGNED_BYTE,
                    self.width as i32,
                    self.height as i32,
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
    let parts: [([f64; 3], [f64; 3], f64, [f32; 4]); 2] = [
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

impl Drop for Renderer<'_> {
    fn drop(&mut self) {
        // SAFETY: made in new(), freed once, context first, then GL state.
        unsafe {
            ffi::mjr_freeContext(&mut *self.context);
            ffi::mjv_freeScene(&mut *self.scene);
            ffi::OSMesaDestroyContext(self.ctx);
        }
    }
}
