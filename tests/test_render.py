import numpy as np

from wovenscan.render import render_scalar_map


def test_render_scalar_map_png(tmp_path):
    import cv2
    import trimesh

    m = trimesh.creation.icosphere(3)
    vals = m.vertices[:, 2].copy()
    vals[:10] = np.nan
    out = render_scalar_map(m.vertices, vals, tmp_path / "map.png", faces=m.faces,
                            title="z", scalar_bar_title="z [mm]", highlight_above=0.8,
                            window_size=(320, 240))
    img = cv2.imread(str(out))
    assert img.shape == (240, 320, 3)
    # not a blank picture: the sphere and the red highlight are there
    assert img.std() > 10
    red = (img[:, :, 2] > 200) & (img[:, :, 1] < 60) & (img[:, :, 0] < 60)
    assert red.sum() > 20
