"""The paper's comparisons: `compare` (the earlier method against the new one, and Table 1:
`python -m handsculpt.paper.compare`), `compare_hands` (the two-hand rules on the paper's meshes:
`python -m handsculpt.paper.compare_hands`) and `two_palms` (its scene: two palms facing each
other)."""
