"""Writes the soil scenarios scenarios/{trench,grading,loading-cycle}.toml
from scenarios/dig-cycle.toml (its machine, sensor and controller tables)
and the tip waypoints below. Run from anywhere: python3 scripts/soil_scenarios.py
The waypoints respect the machine's reach and its bucket curl (q_bucket <=
108 deg: a load is held at pitch ~145 deg only with the arm crowded in, so
the spoil heap lies by the tracks) and its pump (106 L/min: the curl, the
lift and the return take 2.5-5 s); `imstwin check` passes on each file.
"""
import re, sys
import os
HERE = os.path.dirname(os.path.abspath(__file__))
SCEN = os.path.join(HERE, '..', 'scenarios')
src = open(os.path.join(SCEN, 'dig-cycle.toml')).read()
# the shared hardware/controller part: from [machine] to before [trajectory]
head = src[src.index('[machine]'):src.index('[trajectory]')]
def wp(t, x, z, p, c=''):
    return f'  {{ t = {t:5.1f}, x_m = {x:.2f}, z_m = {z:6.2f}, pitch_deg = {p:6.2f} }},' + (f'  # {c}' if c else '')
def write(name, desc, comment, duration, wps, soil, shots, seed):
    text = comment + f'description = "{desc}"\nduration = {duration}\nseed = {seed}\n\n' + head
    text += '[trajectory]\nkind = "tip"\nwaypoints = [\n' + '\n'.join(wps) + '\n]\n\n' + soil + '\n[snapshots]\ntimes = ' + shots + '\n'
    open(os.path.join(SCEN, f'{name}.toml'), 'w').write(text)

def dig(t0, depth, x_in=4.70, x_out=4.00, over=(4.70, 0.40), lift=(2.40, 1.10)):
    d = depth
    return [
        wp(t0 + 0.0, over[0], over[1], 75.0, 'over the cut'),
        wp(t0 + 2.0, x_in, -d, 85.0, f'penetrate to {d:.2f} m'),
        wp(t0 + 5.0, x_out, -d, 95.0, 'drag'),
        wp(t0 + 7.5, x_out - 0.25, -d + 0.35, 138.0, 'curl'),
        wp(t0 + 11.0, lift[0], lift[1], 145.0, 'lift over the spoil heap'),
        wp(t0 + 14.0, lift[0], lift[1], 80.0, 'dump'),
    ], t0 + 19.0

def trench(depths, name, desc, comment, shots, target, seed=5):
    wps = [wp(0.0, 3.90, 0.05, 65.47, 'home')]
    t = 2.8
    for d in depths:
        w, t = dig(t, d)
        wps += w
    wps.append(wp(t, 3.90, 0.30, 65.0, 'back to home'))
    wps.append(wp(t + 1.0, 3.90, 0.30, 65.0, ''))
    soil = '''[soil]
enabled = true
class = "loam"
[soil.terrain.initial]
kind = "flat"
z_m = 0.0
''' + target
    write(name, desc, comment, round(t + 1.0, 1), wps, soil, shots, seed)
    return t

def grade_pass(t0, z, x0, x1, pitch, lift=(2.40, 1.10)):
    return [
        wp(t0 + 0.0, x0 - 0.2, z + 0.35, pitch - 20.0, 'over the start'),
        wp(t0 + 2.0, x0, z, pitch, f'down to the plane at {z:.2f} m'),
        wp(t0 + 7.0, x1, z, pitch, 'drag the edge along the plane, floor level'),
        wp(t0 + 9.5, x1 - 0.25, z + 0.35, 138.0, 'curl'),
        wp(t0 + 13.0, lift[0], lift[1], 145.0, 'lift over the spoil heap'),
        wp(t0 + 16.0, lift[0], lift[1], 80.0, 'dump'),
    ], t0 + 21.0

def grading(x0=4.45, x1=3.45, pitch=110.0):
    wps = [wp(0.0, 3.90, 0.05, 65.47, 'home')]
    t = 3.0
    for k in range(2):
        w, t = grade_pass(t, -0.05, x0, x1, pitch)
        wps += w
    wps.append(wp(t, 3.90, 0.30, 65.0, 'back to home'))
    wps.append(wp(t + 1.0, 3.90, 0.30, 65.0, ''))
    # A rough surface: humps and hollows of 4-12 cm over the strip.
    pts = [[2.0, 0.0], [3.2, 0.0], [3.4, 0.06], [3.6, -0.02], [3.8, 0.10], [4.0, 0.03],
           [4.2, 0.12], [4.4, 0.01], [4.6, 0.08], [4.8, -0.03], [5.0, 0.0], [6.0, 0.0]]
    soil = '''[soil]
enabled = true
class = "loam"
# A rough strip: humps and hollows of 3-12 cm (the same across y).
[soil.terrain.initial]
kind = "profile"
points = [''' + ', '.join(f'[{x:.2f}, {z:.2f}]' for x, z in pts) + ''']

# The plane to grade to: 5 cm below the old level, along the drag, across
# the bucket's inside.
[soil.target]
z_m = -0.05
x_m = [3.70, 4.30]
y_m = [-0.30, 0.30]
'''
    write('grading', 'grading a rough strip to a plane 5 cm below it: two passes with the floor level',
          '''# Levelling on soil (the paper's flat-ground task, on a terrain): the
# bucket's floor is held level and its edge dragged along the target plane,
# twice, cutting the humps; the cut soil is dumped by the tracks. The
# surface against the plane is the metric ([soil.target]: RMS and worst
# deviation at the end). Written by scripts/soil_scenarios.py.
''', round(t + 1.0, 1), wps, soil, '[10.0, 24.0, 45.0]', 7)

def loading():
    wps = [wp(0.0, 3.90, 0.05, 65.47, 'home')]
    t = 2.8
    for d in [0.30, 0.45]:
        w, t = dig(t, d, x_in=4.55, x_out=3.85, over=(4.55, 0.40))
        wps += w
    wps.append(wp(t, 3.90, 0.30, 65.0, 'back to home'))
    wps.append(wp(t + 1.0, 3.90, 0.30, 65.0, ''))
    soil = '''[soil]
enabled = true
class = "loam"
[soil.terrain.initial]
kind = "flat"
z_m = 0.0
'''
    write('loading-cycle', 'loading cycle: two digs dumped onto one heap by the tracks (where a truck would stand)',
          '''# Two dig-carry-dump cycles from one pit onto one heap at a fixed place
# (where a truck would stand, by the tracks): the second dig meets the pit
# the first left, the heap grows and settles at the repose angle. The mass
# ledger (terrain + bucket + heap ahead + in the air = the initial soil)
# is checked over this run in tests/terrain.rs. Written by
# scripts/soil_scenarios.py.
''', round(t + 1.0, 1), wps, soil, '[12.0, 19.0, 38.0]', 11)


if __name__ == '__main__':
    trench([0.15, 0.30, 0.45, 0.60], 'trench',
        'trench: four passes 0.15 m deeper each to 0.6 m in loam, spoil dumped by the tracks',
        """# A trench dug in four passes to a target depth of 0.6 m: each pass
# penetrates 0.15 m below the floor the last one left (the terrain
# remembers: the second pass meets the first pass's floor), drags 0.7 m
# toward the machine, curls the load in, lifts it over the spoil heap by the
# tracks and curls out. The floor against the 0.6 m plane is the metric
# [soil.target]; the walls settle to loam's wall angle as they are cut.
# Written by scripts/soil_scenarios.py.
""", '[21.8, 40.8, 59.8, 78.8]', """
# The trench floor the passes should reach: 0.6 m deep over the drag's
# middle, across the bucket's inside.
[soil.target]
z_m = -0.6
x_m = [4.10, 4.60]
y_m = [-0.30, 0.30]
""")
    grading()
    loading()
