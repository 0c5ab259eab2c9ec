"""The structured builders' hexahedral meshes from Gmsh's built-in kernel (``geometry.grid.grid_boxes``
with cell = "hexahedron": the boxes as one conforming model, no boolean operation), checked
against the mesh of OpenCASCADE's fragment of the same boxes (its way for tetrahedra, and for
every cell before).  Both meshes are made here, on this rank; every cell and every tagged facet
must be the other's (the same region or surface name, the same midpoint to 1e-9 mm).  A box not
joined to its neighbour, a lost or doubled face, a facet on the wrong surface: each changes a
midpoint set."""

import numpy as np
import pytest
from dolfinx import mesh as dmesh
from mpi4py import MPI

import geometry.actuator
import geometry.cuff
from geometry import create_mesh, grid


def _tagged_midpoints(mesh, tags_of_mesh, names: dict[str, int], dim: int) -> dict[str, np.ndarray]:
    """name -> the sorted midpoints (rounded to 1e-9 mm) of the entities of that tag."""
    out = {}
    for name, tag in names.items():
        entities = tags_of_mesh.indices[tags_of_mesh.values == tag]
        mid = dmesh.compute_midpoints(mesh, dim, entities)
        out[name] = np.array(sorted(map(tuple, np.round(mid, 9))))
    return out


def _both(monkeypatch, module, name: str, dims: dict, h: float):
    """The hexahedral meshes of the built-in model and of the fragment (``grid_boxes``'s two ways)."""
    built = create_mesh(name, dims, h, 1, MPI.COMM_SELF, cell="hexahedron")
    monkeypatch.setattr(module, "grid_boxes", lambda cells, _cell: grid.grid_boxes(cells, "tetrahedron"))
    reference = create_mesh(name, dims, h, 1, MPI.COMM_SELF, cell="hexahedron")
    monkeypatch.undo()
    return built, reference


CASES = [
    (geometry.actuator, "actuator", {"fiber_layer_mm": 0.5, "root_zone_mm": 1.0, "tip_zone_mm": 1.0,
                                     "zone_size_factor": 0.25}, 4.0),
    (geometry.actuator, "actuator", {"fiber_layer_mm": 0.5, "half": False, "fixation_mm": 10.0, "cube_mm": 5.0,
                                     "length_mm": 30.0}, 6.0),
    (geometry.cuff, "cuff", {}, 8.0),
    (geometry.cuff, "cuff", {"model": "A"}, 12.0),
]


@pytest.mark.parametrize("module, name, dims, h", CASES, ids=["actuator_zones", "actuator_full", "cuff", "cuff_A"])
def test_grid_boxes_hexahedra_are_the_fragments(monkeypatch, module, name, dims, h):
    (mesh, ct, ft, tags), (mesh_r, ct_r, ft_r, tags_r) = _both(monkeypatch, module, name, dims, h)
    assert tags.cells == tags_r.cells and tags.facets == tags_r.facets
    assert tags.cells_expected == tags_r.cells_expected
    n = mesh.topology.index_map(3).size_local
    assert mesh.topology.cell_type.name == "hexahedron"
    assert n == mesh_r.topology.index_map(3).size_local == tags.cells_expected // 6
    for dim, (a, b) in ((3, (ct, ct_r)), (2, (ft, ft_r))):
        names = tags.cells if dim == 3 else tags.facets
        built, reference = _tagged_midpoints(mesh, a, names, dim), _tagged_midpoints(mesh_r, b, names, dim)
        for key in names:
            assert built[key].shape == reference[key].shape, (dim, key)
            assert np.allclose(built[key], reference[key], atol=1e-9, rtol=0), (dim, key)
