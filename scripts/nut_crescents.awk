# Splits the dihedral deviation of an offset of the ABC nut (gallery/NH-Rep__00000006)
# by where its feature edges lie; input: the CSV of `wnoffset check ... --dihedral-csv`.
# Why: at -2% the exact offset has no chamfer where its top circle touched a hex side (README).
# Feature edges of the nut's chamfer crescents (patches 3-6, 13, 14) by their
# angle (degrees) from the nearest point where the top circle touches a hex side.
BEGIN { FS = ","; pi = atan2(0, -1) }
NR > 1 {
  c = ($7 ~ /^(3|4|5|6|13|14)$/ || $8 ~ /^(3|4|5|6|13|14)$/)
  if (!c) { n_o++; s_o += $11; next }
  phi = atan2($5, $4) * 180 / pi; phi = phi - 60 * int(phi / 60); if (phi < 0) phi += 60
  off = (phi < 30) ? phi : 60 - phi
  if (off < 13.5) { n_a++; s_a += $11 } else if (off < 17) { n_b++; s_b += $11 } else { n_c++; s_c += $11 }
}
END {
  printf "within 13.5 deg (the chamfer vanishes): %d edges, mean %.2f\n", n_a, s_a / n_a
  printf "13.5-17 deg (its new tips):            %d edges, mean %.2f\n", n_b, s_b / n_b
  printf "beyond 17 deg:                          %d edges, mean %.2f\n", n_c, s_c / n_c
  printf "other feature edges:                    %d edges, mean %.2f\n", n_o, s_o / n_o
  printf "all but the vanishing part:             %d edges, mean %.2f\n", n_b + n_c + n_o, (s_b + s_c + s_o) / (n_b + n_c + n_o)
}
