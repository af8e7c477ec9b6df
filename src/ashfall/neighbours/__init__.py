"""Tree and neighbour search: a compiled kd-tree and CSR neighbour lists built from it.

Typical use, once per step (or whenever the list's skin is used up)::

    tree = build_tree(x, box.ndim, box)
    nbrs = find_neighbours(tree, x, kernel_radius * h * (1.0 + skin), box)
    nbrs.row(a)  # neighbours of particle a

and, with block time steps, at each substep after ``tree.refit(x)``::

    nbrs = find_neighbours(tree, x, radius, box, active=active)  # rows of the active only

Modules: :mod:`~ashfall.neighbours.tree` (the tree and its build), :mod:`~ashfall.neighbours.walk`
(node-box distances and leaf walks), :mod:`~ashfall.neighbours.pairs` (the pair tests),
:mod:`~ashfall.neighbours.rows` (assembly of the CSR rows) and :mod:`~ashfall.neighbours.search`
(the entry that runs them). Gravity and ray tracing walk the same :class:`Tree` with their own
node data (see its arrays and the node layout in :mod:`ashfall.neighbours.tree`, and the walk
pattern in :mod:`ashfall.neighbours.walk`).
"""

# The compiled passes call one another across tree, walk, pairs, rows and _periodic. Numba's
# cache checks only the file that defines a function, not the files of the functions it
# calls (which it compiles in), so after editing one of these modules delete the package's
# __pycache__ for its callers to be compiled again.
from ashfall.neighbours.density import SKIN
from ashfall.neighbours.search import NeighbourList, find_neighbours, neighbour_search_cost
from ashfall.neighbours.tree import DEFAULT_LEAF_SIZE, Tree, build_tree

__all__ = [
    "DEFAULT_LEAF_SIZE",
    "SKIN",
    "NeighbourList",
    "Tree",
    "build_tree",
    "find_neighbours",
    "neighbour_search_cost",
]
