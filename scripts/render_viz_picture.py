"""Renders docs/images/vgdp_viz.png from a .rrd written by vgdp-viz (matplotlib: rerun's viewer needs a display).

    vgdp-viz --env.type=vgdp_franka --env.image_size=192 --steps 1 --save /tmp/live.rrd
    .venv/bin/python scripts/render_viz_picture.py /tmp/live.rrd docs/images/vgdp_viz.png 0
"""
import sys
from itertools import product
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from rerun.experimental import RrdReader


def entity(path, name):
    rows = {}
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == "/" + name:
            table = chunk.to_record_batch().to_pydict()
            for i in range(chunk.num_rows):
                rows.setdefault(table.get("frame_index", [None] * chunk.num_rows)[i], {}).update(
                    {k: v[i] for k, v in table.items() if ":" in k})
    return rows


rrd, out, frame = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
cloud = entity(rrd, "world/cloud")[frame]
points = np.asarray(cloud["Points3D:positions"])
colours = np.asarray(cloud["Points3D:colors"])
colours = np.stack([(colours >> s) & 255 for s in (24, 16, 8)], axis=1) / 255.0  # rerun packs RGBA in a u32
box = entity(rrd, "world/crop_box")[None]
centre, half = np.asarray(box["Boxes3D:centers"][0]), np.asarray(box["Boxes3D:half_sizes"][0])
pose = entity(rrd, "world/camera")[frame]
rotation = np.asarray(pose["Transform3D:mat3x3"][0]).reshape(3, 3).T  # stored column-major
translation = np.asarray(pose["Transform3D:translation"][0])
pinhole = entity(rrd, "world/camera/image")[None]
k = np.asarray(pinhole["Pinhole:image_from_camera"][0]).reshape(3, 3).T
width, height = pinhole["Pinhole:resolution"][0]
rgb_row, depth_row = entity(rrd, "world/camera/image/rgb")[frame], entity(rrd, "world/camera/image/depth")[frame]
rgb = np.asarray(rgb_row["Image:buffer"][0], dtype=np.uint8).reshape(int(height), int(width), 3)
depth = np.asarray(depth_row["DepthImage:buffer"][0], dtype=np.uint8).view(np.float32).reshape(int(height), int(width))

figure = plt.figure(figsize=(11, 6), dpi=110)
axes = figure.add_subplot(1, 2, 1, projection="3d", position=[0.0, 0.0, 0.62, 1.0])
axes.scatter(*points.T, c=colours, s=2, depthshade=False)
signs = np.array(list(product((-1, 1), repeat=3)))
corners = centre + half * signs
for a, b in product(range(8), repeat=2):
    if a < b and np.abs(signs[a] - signs[b]).sum() == 2:  # corners one edge apart
        axes.plot(*corners[[a, b]].T, color="orange", lw=1)
depth_plane = 0.25
image_corners = np.array([[0, 0, 1], [width, 0, 1], [width, height, 1], [0, height, 1]]) @ np.linalg.inv(k).T
frustum = (image_corners * depth_plane) @ rotation.T + translation
for corner in frustum:
    axes.plot(*np.stack([translation, corner]).T, color="k", lw=0.8)
axes.plot(*np.vstack([frustum, frustum[:1]]).T, color="k", lw=0.8)
for axis, colour in zip(np.eye(3) * 0.2, ("r", "g", "b"), strict=True):
    axes.plot(*np.stack([np.zeros(3), axis]).T, color=colour, lw=2)
everything = np.vstack([points, corners, frustum, translation[None]])
middle, span = (everything.max(0) + everything.min(0)) / 2, (everything.max(0) - everything.min(0)).max() / 2
axes.set(xlim=(middle[0] - span, middle[0] + span), ylim=(middle[1] - span, middle[1] + span),
         zlim=(middle[2] - span, middle[2] + span), xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
axes.view_init(elev=28, azim=-150)
axes.set_title("world/cloud in the base frame, crop box, camera frustum, base axes", fontsize=9)
for index, (image, title) in enumerate(((rgb, "world/camera/image/rgb"), (depth, "world/camera/image/depth (m)"))):
    panel = figure.add_axes([0.60, 0.52 - index * 0.48, 0.32, 0.42])
    shown = panel.imshow(image, cmap=None if image.ndim == 3 else "viridis")
    panel.set_title(title, fontsize=9)
    panel.axis("off")
    if image.ndim == 2:
        figure.colorbar(shown, ax=panel, fraction=0.046)
figure.savefig(out)
print("wrote", out, points.shape)
