"""MJCF model of a point maze with D4RL maze2d dynamics, generated from a :class:`Layout`.

Dynamics as in D4RL ``pointmaze/maze_model.py``: a sphere (r = 0.1, density 1000, so m = 4.19 kg) on two
slide joints (x, y) with damping 1, two motor actuators (ctrlrange [-1, 1], gear 100), no gravity,
Euler integration with timestep 0.01, frictionless contacts (condim 1) against walls made of the unit
wall cells (1 m boxes, 0.4 m high). The velocity clip to +-5 m/s is applied by the env after every step.
By default the wall cells are merged into rectangles and walls out of reach are left out
(``wall_boxes``): same solid as seen by the particle and its rays, far fewer geoms, ~3x faster steps.

Perception (our addition, replaces D4RL's top-down images): ``N_RAYS`` = 16 rangefinder sites on the
particle, in the horizontal plane, ray i at angle i * 22.5 deg from +x, counter-clockwise. MuJoCo's
rangefinder never hits the body that carries the site (the particle) and a horizontal ray at z = 0 never
meets the floor plane at z = -0.1, so rays see walls only. The floor does not collide with anything.
"""
from __future__ import annotations

import math

import numpy as np

from sim_bridge.maze.layout import Layout

N_RAYS = 16
RAY_ANGLES = np.arange(N_RAYS) * (2.0 * math.pi / N_RAYS)  # radians, ray 0 along +x, counter-clockwise
PARTICLE_RADIUS = 0.1
TIMESTEP = 0.01
GEAR = 100.0
DAMPING = 1.0


def visible_walls(layout: Layout) -> np.ndarray:
    """Wall cells with a free cell among their 8 neighbours: the only walls the particle can touch or a
    ray from a free cell can hit first (a ray leaves a free cell through an edge or a corner)."""
    free = np.pad(~layout.walls, 1, constant_values=False)
    near = np.zeros_like(layout.walls)
    n_rows, n_cols = layout.walls.shape
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            near |= free[1 + dr:1 + dr + n_rows, 1 + dc:1 + dc + n_cols]
    return layout.walls & near


def wall_boxes(layout: Layout, merge: bool = True) -> list[tuple[float, float, float, float]]:
    """Wall boxes as (x, y, half_x, half_y) in world metres.

    ``merge=False``: one unit box per wall cell (D4RL). ``merge=True``: the visible wall cells merged into
    rectangles (maximal runs along rows, then runs with equal columns stacked over consecutive rows). The
    union is the same solid for everything the particle and the rays can reach, with ~5-10x fewer geoms,
    and MuJoCo's rangefinder cost grows linearly with the geom count.
    """
    if not merge:
        return [(*layout.cell_to_xy((int(r), int(c))), 0.5, 0.5) for r, c in zip(*np.nonzero(layout.walls))]
    cells = visible_walls(layout)
    runs: dict[tuple[int, int], list[int]] = {}  # (c0, c1) -> rows where this exact run exists
    for r in range(layout.n_rows):
        c = 0
        while c < layout.n_cols:
            if cells[r, c]:
                c0 = c
                while c + 1 < layout.n_cols and cells[r, c + 1]:
                    c += 1
                runs.setdefault((c0, c), []).append(r)
            c += 1
    boxes = []
    for (c0, c1), rows in sorted(runs.items()):
        start = prev = rows[0]
        for r in rows[1:] + [None]:
            if r is not None and r == prev + 1:
                prev = r
                continue
            # rows start..prev (top to bottom), columns c0..c1
            x = (c0 + c1) / 2.0
            y = layout.n_rows - 1 - (start + prev) / 2.0
            boxes.append((x, y, (c1 - c0 + 1) / 2.0, (prev - start + 1) / 2.0))
            if r is not None:
                start = prev = r
    return boxes


def maze_mjcf(layout: Layout, range_max: float = 4.0, merge_walls: bool = True) -> str:
    """The MJCF XML text of ``layout`` (world frame: cell centre of row r, col c at x = c, y = n_rows-1-r).

    The particle body sits at the world origin, so the slide joints' qpos is the world position.
    """
    if not range_max > 0:
        raise ValueError(f"range_max must be > 0, got {range_max}")
    gx, gy = layout.cell_to_xy(layout.goal)
    walls = [f'    <geom name="wall_{i}" class="wall" pos="{x:g} {y:g} 0" size="{hx:g} {hy:g} 0.2"/>'
             for i, (x, y, hx, hy) in enumerate(wall_boxes(layout, merge_walls))]
    sites = []
    sensors = []
    for i, a in enumerate(RAY_ANGLES):
        zaxis = f"{math.cos(a):.9f} {math.sin(a):.9f} 0"
        sites.append(f'      <site name="ray_{i:02d}" pos="0 0 0" zaxis="{zaxis}" size="0.01" group="4"/>')
        sensors.append(f'    <rangefinder name="range_{i:02d}" site="ray_{i:02d}" cutoff="{range_max:g}"/>')
    cx, cy = (layout.n_cols - 1) / 2.0, (layout.n_rows - 1) / 2.0
    half = max(layout.n_cols, layout.n_rows) / 2.0 + 1.0
    nl = "\n"
    return f"""<mujoco model="point_maze_{layout.name}">
  <compiler inertiafromgeom="true" angle="radian"/>
  <option timestep="{TIMESTEP}" gravity="0 0 0" iterations="20" integrator="Euler"/>
  <default>
    <joint damping="{DAMPING:g}" limited="false"/>
    <geom friction=".5 .1 .1" density="1000" margin="0.002" condim="1" contype="2" conaffinity="1"/>
    <default class="wall">
      <geom type="box" size="0.5 0.5 0.2" rgba=".7 .5 .3 1"/>
    </default>
  </default>
  <visual>
    <headlight ambient=".4 .4 .4" diffuse=".8 .8 .8" specular="0.1 0.1 0.1"/>
  </visual>
  <worldbody>
    <geom name="floor" type="plane" pos="{cx:g} {cy:g} -0.1" size="{half:g} {half:g} 0.25" contype="0"
          conaffinity="0" rgba=".2 .3 .4 1"/>
    <site name="goal" pos="{gx:g} {gy:g} 0" size="0.2" rgba=".6 .3 .3 1" group="1"/>
    <body name="particle" pos="0 0 0">
      <joint name="ball_x" type="slide" pos="0 0 0" axis="1 0 0"/>
      <joint name="ball_y" type="slide" pos="0 0 0" axis="0 1 0"/>
      <geom name="particle_geom" type="sphere" size="{PARTICLE_RADIUS:g}" rgba="0 0 1 1" contype="1"/>
{nl.join(sites)}
    </body>
{nl.join(walls)}
  </worldbody>
  <actuator>
    <motor name="motor_x" joint="ball_x" ctrlrange="-1 1" ctrllimited="true" gear="{GEAR:g}"/>
    <motor name="motor_y" joint="ball_y" ctrlrange="-1 1" ctrllimited="true" gear="{GEAR:g}"/>
  </actuator>
  <sensor>
{nl.join(sensors)}
  </sensor>
</mujoco>
"""
