"""map_io: map_server PGM + YAML, written and read back; hand-written files in the
formats map_server reads (P2 and P5, trinary/scale/raw, negate); malformed files."""
import numpy as np
import pytest
import yaml
from robovac_mapping.errors import MappingError
from robovac_mapping.log_odds_grid import LogOddsGrid
from robovac_mapping.map_io import load_map, save_map

ORIGIN = (-4.25, 1.5, 0.3)


def all_values_map():
    """Every value -1..100 at least once, plus a random rest; 7 rows x 30 cols."""
    rng = np.random.default_rng(0)
    occ = rng.integers(-1, 101, size=(7, 30)).astype(np.int8)
    occ.flat[:102] = np.arange(-1, 101)
    return occ


def write_map(tmp_path, pgm_bytes, meta, name='m'):
    (tmp_path / f'{name}.pgm').write_bytes(pgm_bytes)
    meta = {'image': f'{name}.pgm', 'resolution': 0.05, 'origin': [0.0, 0.0, 0.0],
            'negate': 0, 'occupied_thresh': 0.65, 'free_thresh': 0.196, **meta}
    path = tmp_path / f'{name}.yaml'
    path.write_text(yaml.safe_dump(meta))
    return path


# ----------------------------------------------------------------------------- round trips

def test_raw_round_trip_is_exact_for_every_value(tmp_path):
    occ = all_values_map()
    yaml_path, pgm_path = save_map(tmp_path / 'room', occ, 0.05, ORIGIN)
    assert (yaml_path.name, pgm_path.name) == ('room.yaml', 'room.pgm')
    back, res, origin = load_map(yaml_path)
    assert back.dtype == np.int8
    np.testing.assert_array_equal(back, occ)
    assert res == 0.05 and origin == ORIGIN          # floats written exactly (repr)


def test_files_are_map_server_format(tmp_path):
    occ = np.full((3, 4), -1, dtype=np.int8)
    occ[2, 0] = 100                                  # highest row y = top row of the image
    occ[0, 3] = 0
    yaml_path, pgm_path = save_map(tmp_path / 'm', occ, 0.1, (1.0, 2.0, 0.0),
                                   mode='trinary')
    data = pgm_path.read_bytes()
    lines = data.split(b'\n', 3)
    assert lines[0] == b'P5' and lines[1].startswith(b'#') and lines[2] == b'4 3'
    assert lines[3][:4] == b'255\n'
    pixels = np.frombuffer(lines[3][4:], dtype=np.uint8).reshape(3, 4)
    assert pixels[0, 0] == 0 and pixels[2, 3] == 254 and pixels[1, 1] == 205
    meta = yaml.safe_load(yaml_path.read_text())
    assert meta == {'image': 'm.pgm', 'mode': 'trinary', 'resolution': 0.1,
                    'origin': [1.0, 2.0, 0.0], 'negate': 0, 'occupied_thresh': 0.65,
                    'free_thresh': 0.196}


def test_trinary_round_trip_is_exact_for_unknown_free_occupied(tmp_path):
    occ = np.random.default_rng(1).choice(np.array([-1, 0, 100], dtype=np.int8), (20, 9))
    back, _, _ = load_map(save_map(tmp_path / 't', occ, 0.05, ORIGIN, mode='trinary')[0])
    np.testing.assert_array_equal(back, occ)
    # Other values are thresholded on the way out: <= 25 free, >= 65 occupied, else -1.
    mid = np.array([[10, 25, 26, 64, 65, 90]], dtype=np.int8)
    back, _, _ = load_map(save_map(tmp_path / 't2', mid, 0.05, ORIGIN, mode='trinary')[0])
    np.testing.assert_array_equal(back, [[0, 0, -1, -1, 100, 100]])


def test_scale_round_trip_within_one_and_refuses_unknown(tmp_path):
    occ = np.clip(all_values_map(), 0, 100).astype(np.int8)
    back, _, _ = load_map(save_map(tmp_path / 's', occ, 0.05, ORIGIN, mode='scale')[0])
    assert np.max(np.abs(back.astype(int) - occ)) <= 1
    np.testing.assert_array_equal(back[occ == 0], 0)
    np.testing.assert_array_equal(back[occ == 100], 100)
    with pytest.raises(MappingError, match='alpha'):
        save_map(tmp_path / 's2', all_values_map(), 0.05, ORIGIN, mode='scale')


def test_grid_export_survives_save_and_load(tmp_path):
    rng = np.random.default_rng(2)
    occ = rng.choice(np.array([-1, 0, 100, 30, 50, 60], dtype=np.int8), (40, 60))
    grid = LogOddsGrid.from_occupancy(occ, 0.05, (-1.5, -1.0))
    yaml_path, _ = save_map(tmp_path / 'g', grid.to_occupancy(), grid.resolution,
                            (*grid.origin, 0.0))
    back, res, origin = load_map(yaml_path)
    again = LogOddsGrid.from_occupancy(back, res, origin)
    np.testing.assert_array_equal(again.to_occupancy(), occ)
    assert again.origin == grid.origin
    with pytest.raises(MappingError, match='yaw'):
        LogOddsGrid.from_occupancy(back, res, (0.0, 0.0, 0.5))


# ----------------------------------------------------------------------------- reading

def test_reads_ascii_p2_with_comments_trinary(tmp_path):
    pgm = b'P2\n# a comment\n3 2 # trailing\n255\n0 254 205\n205 254 0\n'
    path = write_map(tmp_path, pgm, {'mode': 'trinary'})
    occ, res, origin = load_map(path)
    # image row 0 is the top (highest y): it becomes the last grid row
    np.testing.assert_array_equal(occ, [[-1, 0, 100], [100, 0, -1]])
    assert res == 0.05 and origin == (0.0, 0.0, 0.0)


def test_missing_mode_is_trinary_and_025_free_thresh_reads_205_as_free(tmp_path):
    """map_server's own rule, documented rather than fixed: with free_thresh 0.25 the
    unknown grey 205 (occ 0.196) reads as free. Our writer puts 0.196 in the YAML."""
    pgm = b'P5 2 1 255\n' + bytes([205, 0])
    path = write_map(tmp_path, pgm, {'free_thresh': 0.25})
    occ, _, _ = load_map(path)
    np.testing.assert_array_equal(occ, [[0, 100]])


def test_reads_scale_and_negate_as_nav2(tmp_path):
    pixels = bytes([255, 191, 128, 90, 0])           # occ 0, 0.251, 0.498, 0.647, 1
    path = write_map(tmp_path, b'P5\n5 1\n255\n' + pixels,
                     {'mode': 'scale', 'free_thresh': 0.25})
    occ, _, _ = load_map(path)
    expected = [0, round((64 / 255 - 0.25) / 0.4 * 100), round((127 / 255 - 0.25) / 0.4 * 100),
                round((165 / 255 - 0.25) / 0.4 * 100), 100]
    np.testing.assert_array_equal(occ, [expected])
    path = write_map(tmp_path, b'P5\n5 1\n255\n' + pixels,
                     {'mode': 'trinary', 'negate': 1}, name='neg')
    occ, _, _ = load_map(path)
    np.testing.assert_array_equal(occ, [[100, 100, -1, -1, 0]])     # occ = shade


def test_reads_16_bit_raw(tmp_path):
    values = np.array([[0, 50], [100, 65535]], dtype='>u2')   # raw: shade * 255
    scaled = (values.astype(float) / 255.0 * 65535.0).round().astype('>u2')
    scaled[1, 1] = 65535
    path = write_map(tmp_path, b'P5\n2 2\n65535\n' + scaled.tobytes(), {'mode': 'raw'})
    occ, _, _ = load_map(path)
    np.testing.assert_array_equal(occ, [[100, -1], [0, 50]])


# ----------------------------------------------------------------------------- malformed

@pytest.mark.parametrize('pgm, fault', [
    (b'P6\n2 1\n255\n\x00\x00\x00\x00\x00\x00', 'not a PGM'),
    (b'P5\n2 2\n255\n\x00\x00\x00', 'truncated'),
    (b'P5\n2 x\n255\n\x00\x00', 'header'),
    (b'P5\n0 2\n255\n', 'size'),
    (b'P2\n2 1\n100\n50 200\n', 'maxval'),
    (b'P2\n2 1\n255\n50 abc\n', 'pixel'),
])
def test_malformed_pgm_names_file_and_fault(tmp_path, pgm, fault):
    path = write_map(tmp_path, pgm, {'mode': 'trinary'})
    with pytest.raises(MappingError, match=fault) as err:
        load_map(path)
    assert 'm.pgm' in str(err.value)


GOOD_YAML = ('image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n'
             'occupied_thresh: 0.65\nfree_thresh: 0.2\n')


@pytest.mark.parametrize('text, fault', [
    ('image: m.pgm\nresolution: [0.05\n', 'not valid YAML'),
    ('- just\n- a list\n', 'mapping'),
    (GOOD_YAML.replace('resolution: 0.05\n', ''), "missing key 'resolution'"),
    (GOOD_YAML.replace('0.05', '-0.05'), 'resolution'),
    (GOOD_YAML.replace('[0, 0, 0]', '[0, 0]'), 'origin'),
    (GOOD_YAML.replace('0.65', '0.1'), 'free_thresh < occupied_thresh'),
    (GOOD_YAML + 'mode: fancy\n', 'mode'),
    (GOOD_YAML.replace('m.pgm', 'gone.pgm'), 'gone.pgm: cannot read'),
])
def test_malformed_yaml_names_file_and_fault(tmp_path, text, fault):
    (tmp_path / 'm.pgm').write_bytes(b'P5\n1 1\n255\n\x00')
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(MappingError, match=fault) as err:
        load_map(path)
    assert 'bad.yaml' in str(err.value) or 'gone.pgm' in str(err.value)


def test_the_unbroken_yaml_of_those_cases_loads(tmp_path):
    (tmp_path / 'm.pgm').write_bytes(b'P5\n1 1\n255\n\x00')
    (tmp_path / 'good.yaml').write_text(GOOD_YAML)
    occ, res, origin = load_map(tmp_path / 'good.yaml')
    assert occ.tolist() == [[100]] and res == 0.05 and origin == (0.0, 0.0, 0.0)


def test_missing_yaml_and_bad_save_arguments(tmp_path):
    with pytest.raises(MappingError, match='nothing.yaml'):
        load_map(tmp_path / 'nothing.yaml')
    with pytest.raises(MappingError, match='-1 or 0..100'):
        save_map(tmp_path / 'x', np.array([[101]], dtype=np.int16), 0.05, ORIGIN)
    with pytest.raises(MappingError, match='origin'):
        save_map(tmp_path / 'x', np.zeros((2, 2), dtype=np.int8), 0.05, (0.0, 0.0))
    with pytest.raises(MappingError, match='mode'):
        save_map(tmp_path / 'x', np.zeros((2, 2), dtype=np.int8), 0.05, ORIGIN, mode='png')
    assert not list(tmp_path.iterdir())              # nothing half-written
