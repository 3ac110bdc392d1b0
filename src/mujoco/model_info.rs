//! Read-only model arrays for exporting the model (URDF, Foxglove scene):
//! inertial frames, materials, collision flags and mesh vertices.
//! A second `impl Model` so the export's needs stay out of the simulation's.

use super::{ffi, Model};

impl Model {
    pub fn nmesh(&self) -> usize {
        self.raw().nmesh as usize
    }
    pub fn nmat(&self) -> usize {
        self.raw().nmat as usize
    }
    /// Centre of mass in the body frame [m] (nbody x 3).
    pub fn body_ipos(&self) -> &[[f64; 3]] {
        slice!(self.raw().body_ipos as *const [f64; 3], self.nbody())
    }
    /// Orientation of the principal axes of inertia in the body frame,
    /// (w, x, y, z) (nbody x 4).
    pub fn body_iquat(&self) -> &[[f64; 4]] {
        slice!(self.raw().body_iquat as *const [f64; 4], self.nbody())
    }
    pub fn geom_contype(&self) -> &[i32] {
        slice!(self.raw().geom_contype, self.ngeom())
    }
    pub fn geom_conaffinity(&self) -> &[i32] {
        slice!(self.raw().geom_conaffinity, self.ngeom())
    }
    /// Material of each geom, -1 for none.
    pub fn geom_matid(&self) -> &[i32] {
        slice!(self.raw().geom_matid, self.ngeom())
    }
    /// Mesh (or height field) of each geom, -1 for none.
    pub fn geom_dataid(&self) -> &[i32] {
        slice!(self.raw().geom_dataid, self.ngeom())
    }
    /// Material colours (nmat x 4).
    pub fn mat_rgba(&self) -> &[[f32; 4]] {
        slice!(self.raw().mat_rgba as *const [f32; 4], self.nmat())
    }
    /// Vertices of mesh `mesh` [m] in the mesh frame (the frame the geom's
    /// `geom_pos`/`geom_quat` place), or `None` for a bad index.
    pub fn mesh_vertices(&self, mesh: usize) -> Option<&[[f32; 3]]> {
        let m = self.raw();
        if mesh >= self.nmesh() {
            return None;
        }
        let adr = slice!(m.mesh_vertadr, m.nmesh)[mesh] as usize;
        let num = slice!(m.mesh_vertnum, m.nmesh)[mesh] as usize;
        let all: &[[f32; 3]] = slice!(m.mesh_vert as *const [f32; 3], m.nmeshvert);
        all.get(adr..adr + num)
    }
    /// The mesh named `name`, if the model has one (meshes stay in the
    /// lean model when their visual geoms go).
    pub fn mesh_id(&self, name: &str) -> Option<usize> {
        let c = std::ffi::CString::new(name).ok()?;
        // SAFETY: valid model and C string.
        let id = unsafe { ffi::mj_name2id(self.ptr.as_ptr(), ffi::mjOBJ_MESH as i32, c.as_ptr()) };
        (id >= 0).then_some(id as usize)
    }
    /// True if geom `g` is a mesh.
    pub fn geom_is_mesh(&self, g: usize) -> bool {
        self.geom_type()[g] == ffi::mjGEOM_MESH as i32
    }
}
