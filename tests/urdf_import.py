"""Import a URDF with pip MuJoCo (current) and print, as JSON, what the
Rust test compares with the MJCF: per body mass, centre of mass, principal
inertia and axes; per joint range and damping; per geom body, group,
contype and rgba. Usage: python3 tests/urdf_import.py FILE.urdf [PNG]

With PNG, also render the imported model (offscreen, MUJOCO_GL=osmesa or
egl) from the side, to that file.

MuJoCo's URDF defaults fuse links joined by fixed joints into their parent
and discard visual geoms; both are turned off so that every link is a body
and the visuals are kept (MjSpec compiler options, not edits of the file)."""
import json
import sys

import mujoco
import numpy as np

spec = mujoco.MjSpec.from_file(sys.argv[1])
spec.compiler.fusestatic = False
spec.compiler.discardvisual = False
m = spec.compile()
out = {
    "mujoco_version": mujoco.__version__,
    "bodies": {},
    "joints": {},
    "geoms": [],
}
for b in range(m.nbody):
    out["bodies"][m.body(b).name] = {
        "mass": float(m.body_mass[b]),
        "ipos": m.body_ipos[b].tolist(),
        "iquat": m.body_iquat[b].tolist(),
        "inertia": m.body_inertia[b].tolist(),
    }
for j in range(m.njnt):
    out["joints"][m.joint(j).name] = {
        "range": m.jnt_range[j].tolist(),
        "limited": bool(m.jnt_limited[j]),
        "damping": float(m.dof_damping[m.jnt_dofadr[j]]),
        "axis": m.jnt_axis[j].tolist(),
    }
for g in range(m.ngeom):
    out["geoms"].append({
        "body": m.body(m.geom_bodyid[g]).name,
        "contype": int(m.geom_contype[g]),
        "conaffinity": int(m.geom_conaffinity[g]),
        "rgba": m.geom_rgba[g].tolist(),
        "matid": int(m.geom_matid[g]),
    })
print(json.dumps(out))

if len(sys.argv) > 2:
    # Side view of the front (the machine works in the x-z plane), with a floor.
    spec.worldbody.add_light(pos=[2.0, -6.0, 6.0], dir=[0.0, 0.7, -0.7])
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[6, 6, 0.1],
                            rgba=[0.85, 0.85, 0.82, 1], contype=0, conaffinity=0)
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 800
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    renderer = mujoco.Renderer(m, 800, 1280)
    cam = mujoco.MjvCamera()
    cam.lookat[:] = [2.0, 0.0, 1.6]
    cam.distance = 8.0
    cam.azimuth = 90.0 + 30.0
    cam.elevation = -15.0
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = 1  # visuals (group 1) and collisions (group 0)
    renderer.update_scene(d, camera=cam, scene_option=opt)
    pixels = renderer.render()
    try:
        from PIL import Image
        Image.fromarray(pixels).save(sys.argv[2])
    except ImportError:
        import matplotlib.image
        matplotlib.image.imsave(sys.argv[2], pixels)
