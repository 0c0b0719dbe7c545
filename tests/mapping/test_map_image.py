"""map_image: colours of known cells (row flip, scale), where a path point lands, and the
command line on a synthetic run folder (PNG written, clear errors for bad folders)."""
import math

import numpy as np
import pytest
from PIL import Image
from robovac_mapping.map_image import COLOURS, main, render
from robovac_mapping.map_io import save_map

W, H, RES, ORIGIN, SCALE = 40, 30, 0.05, (-1.025, -0.525), 4   # (0, 0): cell (20, 10)'s centre


def synthetic_maps():
    """40 x 30 cells: free, a wall along row iy = 20, unknown left of ix = 5, a 50 %
    cell, and a cleaned strip along rows iy = 5..7."""
    occ = np.zeros((H, W), dtype=np.int8)
    occ[20, :] = 100
    occ[:, :5] = -1
    occ[25, 10] = 50
    cov = np.where(occ == 0, 0, -1).astype(np.int8)
    cov[5:8, 5:35] = 100
    return occ, cov


def centre(ix, iy):
    """Cell (ix, iy)'s centre in metres."""
    return ORIGIN[0] + (ix + 0.5) * RES, ORIGIN[1] + (iy + 0.5) * RES


def cell_pixel(image, ix, iy):
    """The pixel at the centre of cell (ix, iy): rows flipped, SCALE pixels per cell."""
    return image.getpixel((ix * SCALE + SCALE // 2, (H - 1 - iy) * SCALE + SCALE // 2))


def test_cell_colours_follow_row_flip_and_scale():
    occ, cov = synthetic_maps()
    image = render(occ, cov, RES, ORIGIN, {}, scale=SCALE)
    assert image.mode == 'RGB'
    assert image.width == W * SCALE and image.height >= H * SCALE      # + legend strip
    assert cell_pixel(image, 20, 20) == (0, 0, 0)                        # wall
    assert cell_pixel(image, 2, 12) == (205, 205, 205)                   # unknown
    assert cell_pixel(image, 20, 25) == (255, 255, 255)                  # free, not cleaned
    assert cell_pixel(image, 10, 25) == (128, 128, 128)                  # 50 -> 255 * 0.5
    r, g, b = cell_pixel(image, 20, 6)                                   # cleaned: light green
    assert g > 230 and r < g - 30 and b < g - 30
    # The wall row iy = 20 is image rows (29 - 20) * 4 .. + 3, all black, and no others.
    column = np.asarray(image)[:H * SCALE, 20 * SCALE, 0]
    assert np.flatnonzero(column == 0).tolist() == list(range(9 * SCALE, 10 * SCALE))


def test_grey_ramp_and_no_coverage():
    occ = np.array([[0, 1, 25, 99, 100, -1]], dtype=np.int8)
    image = render(occ, None, RES, (0.0, 0.0), scale=1)
    assert [image.getpixel((i, 0))[0] for i in range(6)] == \
        [255, round(255 * 0.99), round(255 * 0.75), round(255 * 0.01), 0, 205]
    assert image.size == (6, 1)                                  # nothing to explain: no legend


def test_path_points_land_on_their_cells():
    occ, cov = synthetic_maps()
    (x0, y0), (x1, y1) = centre(10, 12), centre(30, 12)
    (x2, y2) = centre(30, 25)
    paths = {'estimate': ([x0, x1, x2], [y0, y1, y2]),
             'ground truth': ([x0], [centre(10, 3)[1]])}
    image = render(occ, cov, RES, ORIGIN, paths, scale=SCALE)
    red, blue = COLOURS['estimate'], COLOURS['ground truth']
    assert cell_pixel(image, 10, 12) == red
    assert cell_pixel(image, 20, 12) == red                      # on the first segment
    assert cell_pixel(image, 30, 25) == red
    assert cell_pixel(image, 20, 18) == (255, 255, 255)          # off the path
    assert cell_pixel(image, 10, 3) == blue                      # a one-point path: a dot
    legend = np.asarray(image)[H * SCALE:]
    for colour in (red, blue):                                   # both in the legend strip
        assert np.all(legend == colour, axis=2).any()


def test_render_rejects_bad_input():
    occ, cov = synthetic_maps()
    with pytest.raises(ValueError, match='coverage shape'):
        render(occ, cov[:-1], RES, ORIGIN, {})
    with pytest.raises(ValueError, match='scale'):
        render(occ, cov, RES, ORIGIN, {}, scale=0)


def write_run(folder, truth_yaw0=math.pi / 2):
    """A run folder: map.yaml/.pgm, map_coverage.yaml/.pgm, estimate.csv and a
    ground_truth.csv in a world frame rotated by truth_yaw0 and shifted by (2, 3)."""
    occ, cov = synthetic_maps()
    save_map(folder / 'map', occ, RES, (*ORIGIN, 0.0))
    save_map(folder / 'map_coverage', cov, RES, (*ORIGIN, 0.0))
    odom = [(0.0, 0.0), (0.5, 0.0), (0.5, 0.3)]                  # cells (20, 10)..(30, 16)
    with open(folder / 'estimate.csv', 'w') as f:
        f.write('t,x,y,yaw\n')
        f.writelines(f'{i * 0.1:.3f},{x},{y},0.0\n' for i, (x, y) in enumerate(odom))
    c, s = math.cos(truth_yaw0), math.sin(truth_yaw0)
    with open(folder / 'ground_truth.csv', 'w') as f:
        f.write('t,x,y,yaw,vacuum,state\n')
        f.writelines(f'{i * 0.1:.3f},{2 + c * x - s * y},{3 + s * x + c * y},'  # p0 + R odom
                     f'{truth_yaw0},1,CLEANING\n' for i, (x, y) in enumerate(odom))
    return odom


def test_main_writes_a_png_with_truth_in_the_odom_frame(tmp_path, capsys):
    write_run(tmp_path)
    assert main([str(tmp_path), '--scale', str(SCALE)]) == 0
    assert 'map.png' in capsys.readouterr().out
    image = Image.open(tmp_path / 'map.png')
    assert image.format == 'PNG' and image.width == W * SCALE
    # Estimate and truth coincide in the odom frame; the truth is drawn last, so blue.
    rgb = image.convert('RGB')
    for ix, iy in [(20, 10), (25, 10), (30, 13), (30, 16)]:       # ends and mid-segments
        assert cell_pixel(rgb, ix, iy) == COLOURS['ground truth']
    assert cell_pixel(rgb, 20, 20) == (0, 0, 0)


def test_main_no_truth_and_output_option(tmp_path):
    write_run(tmp_path)
    out = tmp_path / 'picture.png'
    main([str(tmp_path), '-o', str(out), '--no-truth', '--scale', str(SCALE)])
    image = Image.open(out).convert('RGB')
    assert cell_pixel(image, 30, 13) == COLOURS['estimate']
    assert not np.all(np.asarray(image) == COLOURS['ground truth'], axis=2).any()


def test_main_missing_map_is_a_clear_error(tmp_path):
    write_run(tmp_path)
    (tmp_path / 'map.yaml').unlink()
    with pytest.raises(SystemExit, match=r'map\.yaml: no such file'):
        main([str(tmp_path)])
    with pytest.raises(SystemExit, match='not a directory'):
        main([str(tmp_path / 'nope')])


def test_main_malformed_files_are_clear_errors(tmp_path):
    write_run(tmp_path)
    (tmp_path / 'map.pgm').write_bytes(b'P5\n40 30\n255\n' + b'\0' * 10)
    with pytest.raises(SystemExit, match=r'map\.pgm: truncated PGM'):
        main([str(tmp_path)])
    write_run(tmp_path)
    (tmp_path / 'estimate.csv').write_text('t,x,y,yaw\n0.0,1.0,oops,0.0\n')
    with pytest.raises(SystemExit, match=r"estimate\.csv: line 2: column 'y' is not a number"):
        main([str(tmp_path)])
    (tmp_path / 'estimate.csv').write_text('t,a,b\n0.0,1.0,2.0\n')
    with pytest.raises(SystemExit, match=r'estimate\.csv: missing column\(s\) x, y'):
        main([str(tmp_path)])
