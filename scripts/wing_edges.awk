# Splits the dihedral deviation of an offset of the OCCT wing
# (open/OCCT__wing.brep__gmsh-sewn) by the kind of patch boundary; input: the
# CSV of `wnoffset check ... --dihedral-csv`. Why: most of its "feature
# edges" are the tangent seam along the leading edge, where the upper and
# lower skins meet smoothly (README, "Why the wing at -2% misses").
# Patches: 1 and 2 the inner panel's skins, 3 and 4 the outer panel's.
BEGIN { FS = "," }
NR > 1 {
  a = $9 < 0 ? -$9 : $9
  seam = ($7 == 1 && $8 == 2) || ($7 == 2 && $8 == 1) || ($7 == 3 && $8 == 4) || ($7 == 4 && $8 == 3)
  n++; s += $11
  if (a > 100) { n_t++; s_t += $11 } else if (seam) { n_l++; s_l += $11 } else { n_j++; s_j += $11 }
}
END {
  printf "trailing edge (a 14 deg wedge):      %d edges, mean %.2f, share of the row %.2f\n", n_t, s_t / n_t, s_t / n
  printf "leading edge (tangent seam):         %d edges, mean %.2f, share of the row %.2f\n", n_l, s_l / n_l, s_l / n
  printf "between the panels:                  %d edges, mean %.2f, share of the row %.2f\n", n_j, s_j / n_j, s_j / n
  printf "all:                                 %d edges, mean %.2f\n", n, s / n
}
