import numpy as np

from dentfair_usd.core.directions import (
    TangentFrames,
    directions_to_field,
    field_to_directions,
    front_rings,
    propagate_directions,
    relax_directions,
)
from dentfair_usd.core.normals import vertex_normals


def _frames(case):
    n = vertex_normals(case.truth, case.topo)
    return TangentFrames(n, case.topo.umbrella_rows, case.topo.umbrella_indices), n


def test_field_round_trip_is_sign_invariant(neck):
    frames, n = _frames(neck)
    axial = np.tile([0.0, 0.0, 1.0], (len(n), 1))
    z = directions_to_field(axial, frames.b1, frames.b2)
    np.testing.assert_allclose(directions_to_field(-axial, frames.b1, frames.b2), z)
    back = field_to_directions(z, frames.b1, frames.b2)
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", back, axial)), 1.0, atol=1e-12)


def test_propagation_covers_the_connected_region_and_carries_the_axis(neck):
    frames, n = _frames(neck)
    seeds = np.flatnonzero(np.isclose(neck.truth[:, 2], 1.0, atol=1e-9))
    z_seed = directions_to_field(
        np.tile([0.0, 0.0, 1.0], (seeds.size, 1)), frames.b1[seeds], frames.b2[seeds]
    )
    field, ring = propagate_directions(frames, neck.topo.n_vertices, seeds, z_seed)
    assert np.all(ring >= 0)  # the cylinder is connected: every vertex reached
    assert ring.max() == 30  # 30 rows on either side of the middle row
    d = field_to_directions(field, frames.b1, frames.b2)
    # On a cylinder the axis is parallel: carried, it stays the axis everywhere.
    assert np.degrees(np.arccos(np.abs(d[:, 2]).min())) < 1e-6


def test_propagation_takes_the_callers_rings(neck):
    """Given the seeds' front_rings, the front carries the same field; the rings are used as
    given (a ring cut short leaves the vertices past it without a direction)."""
    frames, n = _frames(neck)
    seeds = np.flatnonzero(np.isclose(neck.truth[:, 2], 1.0, atol=1e-9))
    z_seed = np.ones(seeds.size, dtype=complex)
    nv = neck.topo.n_vertices
    own = propagate_directions(frames, nv, seeds, z_seed)
    ring = front_rings(frames.rows, frames.cols, nv, seeds)
    given = propagate_directions(frames, nv, seeds, z_seed, ring)
    np.testing.assert_array_equal(given[0], own[0])
    np.testing.assert_array_equal(given[1], own[1])
    short = np.where(ring > 5, -1, ring)
    field, back = propagate_directions(frames, nv, seeds, z_seed, short)
    assert back is short and np.all(field[ring > 5] == 0) and np.all(field[ring <= 5] != 0)


def test_propagation_stops_at_unconnected_vertices(neck):
    frames, _ = _frames(neck)
    n = neck.topo.n_vertices
    keep = neck.truth[:, 2] < 1.0  # cut the neck in two: entries within the lower half only
    entries = keep[frames.rows] & keep[frames.cols]
    frames.rows, frames.cols = frames.rows[entries], frames.cols[entries]
    frames.transport = frames.transport[entries]
    field, ring = propagate_directions(frames, n, np.array([0]), np.array([1.0 + 0j]))
    assert np.all(ring[keep] >= 0) and np.all(ring[~keep] == -1)
    assert np.all(field[~keep] == 0)


def test_relaxation_is_sign_invariant_and_keeps_locked_seeds(neck):
    frames, n = _frames(neck)
    rng = np.random.default_rng(0)
    axial = np.tile([0.0, 0.0, 1.0], (len(n), 1))
    noisy = axial + 0.3 * rng.normal(size=axial.shape)
    noisy -= np.einsum("ij,ij->i", noisy, n)[:, None] * n
    noisy /= np.linalg.norm(noisy, axis=1, keepdims=True)
    flips = np.where(rng.random(len(n)) < 0.5, -1.0, 1.0)[:, None]
    locked = np.zeros(len(n), dtype=bool)
    locked[::97] = True
    a = relax_directions(frames, directions_to_field(noisy, frames.b1, frames.b2), locked, 30)
    b = relax_directions(
        frames, directions_to_field(flips * noisy, frames.b1, frames.b2), locked, 30
    )
    np.testing.assert_allclose(a, b, atol=1e-12)  # flipping any input sign changes nothing
    z0 = directions_to_field(noisy, frames.b1, frames.b2)
    np.testing.assert_allclose(np.angle(a[locked]), np.angle(z0[locked]), atol=1e-12)
    # Relaxation pulls the noisy field towards the axis.
    before = np.degrees(np.arccos(np.abs(noisy[:, 2])))
    after = np.degrees(np.arccos(np.abs(field_to_directions(a, frames.b1, frames.b2)[:, 2])))
    assert np.median(after[~locked]) < 0.5 * np.median(before[~locked])
    assert np.all(np.abs(a) <= 1 + 1e-12)


def test_soft_anchor_lets_noisy_seeds_agree(neck):
    frames, n = _frames(neck)
    rng = np.random.default_rng(1)
    seeds = np.zeros(len(n), dtype=bool)
    seeds[np.isclose(neck.truth[:, 2], 1.0, atol=1e-9)] = True
    axial = np.tile([0.0, 0.0, 1.0], (len(n), 1))
    noisy = axial + 0.4 * rng.normal(size=axial.shape)
    noisy -= np.einsum("ij,ij->i", noisy, n)[:, None] * n
    noisy /= np.linalg.norm(noisy, axis=1, keepdims=True)
    z = directions_to_field(noisy, frames.b1, frames.b2)
    locked = relax_directions(frames, z, seeds, 20)
    soft = relax_directions(frames, z, seeds, 20, anchor=1.0)

    def err(f):
        d = field_to_directions(f, frames.b1, frames.b2)
        return np.median(np.degrees(np.arccos(np.abs(d[seeds, 2]))))

    assert err(soft) < 0.9 * err(locked)


def test_transport_is_the_double_angle_of_b1_carried_into_the_neighbours_plane():
    """exp(2 i rho) with rho the angle, in (b1, b2) at i, of b1 at j projected onto i's plane."""
    rng = np.random.default_rng(5)
    n = rng.normal(size=(40, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    rows, cols = rng.integers(0, 40, 200), rng.integers(0, 40, 200)
    frames = TangentFrames(n, rows, cols)
    v = frames.b1[cols] - np.einsum("ij,ij->i", frames.b1[cols], n[rows])[:, None] * n[rows]
    rho = np.arctan2(np.einsum("ij,ij->i", v, frames.b2[rows]),
                     np.einsum("ij,ij->i", v, frames.b1[rows]))
    np.testing.assert_allclose(frames.transport, np.exp(2j * rho), atol=1e-12)
    np.testing.assert_allclose(np.abs(frames.transport), 1.0)


def test_front_rings_are_the_hops_from_the_seeds_the_front_advances_by(neck):
    from dentfair_usd.core.topology import graph_rings

    frames, _ = _frames(neck)
    n = neck.topo.n_vertices
    seeds = np.flatnonzero(np.isclose(neck.truth[:, 2], 1.0, atol=1e-9))
    ring = front_rings(frames.rows, frames.cols, n, seeds)
    assert np.array_equal(ring, graph_rings(neck.topo.adjacency, seeds))
    _, carried = propagate_directions(frames, n, seeds, np.ones(seeds.size, dtype=complex))
    assert np.array_equal(ring, carried)
    assert np.array_equal(front_rings(frames.rows, frames.cols, n, np.array([], int)),
                          np.full(n, -1))
