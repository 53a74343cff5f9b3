// tribo — deformable block for a rigid-indenter job (SPEC §1.2).
// Rendered from templates/gmsh/block.geo; see templates/README.md.
// Job: {{ label }}
// Units: mm. Block [-L,L]² × [-T,0]; the indenter first touches (0,0,0).
// Element size h0 + g·ρ (ρ = distance from the first contact point),
// and hc + g·ρc (ρc = distance from the contact set at the depth the mesh
// resolves, sampled by points 100…), the smaller of the two, capped at hmax. Physical tags: 1 base (fixed), 2 contact face (top,
// inside |x|,|y| <= C), 3 free faces (sides and the top outside C),
// volume 1.
L = {{ half_width_mm }};
T = {{ depth_mm }};
C = {{ contact_half_width_mm }};
h0 = {{ h_fine_mm }};
g = {{ grading }};
hmax = {{ h_max_mm }};
hc = {{ h_cover_mm }};

Point(1) = {-L, -L, -T, hmax}; Point(2) = {L, -L, -T, hmax};
Point(3) = {L, L, -T, hmax};   Point(4) = {-L, L, -T, hmax};
Point(5) = {-L, -L, 0, hmax};  Point(6) = {L, -L, 0, hmax};
Point(7) = {L, L, 0, hmax};    Point(8) = {-L, L, 0, hmax};
Point(9) = {0, 0, 0, h0};
{% for p in cover_points %}Point({{ loop.index0 + 100 }}) = { {{ p[0] }}, {{ p[1] }}, 0, hc };
{% endfor %}Line(1) = {1, 2}; Line(2) = {2, 3}; Line(3) = {3, 4}; Line(4) = {4, 1};
Line(5) = {5, 6}; Line(6) = {6, 7}; Line(7) = {7, 8}; Line(8) = {8, 5};
Line(9) = {1, 5}; Line(10) = {2, 6}; Line(11) = {3, 7}; Line(12) = {4, 8};
Curve Loop(1) = {1, 2, 3, 4};     Plane Surface(1) = {1};   // base z = -T
Curve Loop(3) = {1, 10, -5, -9};  Plane Surface(3) = {3};   // y = -L
Curve Loop(4) = {2, 11, -6, -10}; Plane Surface(4) = {4};   // x = +L
Curve Loop(5) = {3, 12, -7, -11}; Plane Surface(5) = {5};   // y = +L
Curve Loop(6) = {4, 9, -8, -12};  Plane Surface(6) = {6};   // x = -L
{% if split_top %}
// top face split into the contact square |x|,|y| <= C and the frame outside
Point(10) = {-C, -C, 0, hmax}; Point(11) = {C, -C, 0, hmax};
Point(12) = {C, C, 0, hmax};   Point(13) = {-C, C, 0, hmax};
Line(13) = {10, 11}; Line(14) = {11, 12}; Line(15) = {12, 13}; Line(16) = {13, 10};
Curve Loop(2) = {13, 14, 15, 16}; Plane Surface(2) = {2};   // contact square
Curve Loop(7) = {5, 6, 7, 8};     Plane Surface(7) = {7, 2}; // frame
Point{9} In Surface{2};{% if cover_points %}
Point{100:{{ cover_points | length + 99 }}} In Surface{2};{% endif %}
Surface Loop(1) = {1, 2, 3, 4, 5, 6, 7};
Volume(1) = {1};
Physical Surface(1) = {1};
Physical Surface(2) = {2};
Physical Surface(3) = {3, 4, 5, 6, 7};
{% else %}
Curve Loop(2) = {5, 6, 7, 8};     Plane Surface(2) = {2};   // top z = 0
Point{9} In Surface{2};{% if cover_points %}
Point{100:{{ cover_points | length + 99 }}} In Surface{2};{% endif %}
Surface Loop(1) = {1, 2, 3, 4, 5, 6};
Volume(1) = {1};
Physical Surface(1) = {1};
Physical Surface(2) = {2};
Physical Surface(3) = {3, 4, 5, 6};
{% endif %}
Physical Volume(1) = {1};

Field[1] = Distance;
Field[1].PointsList = {9};
Field[2] = Threshold;
Field[2].InField = 1;
Field[2].SizeMin = h0;
Field[2].SizeMax = hmax;
Field[2].DistMin = 0;
Field[2].DistMax = {{ ramp_mm }};   // (hmax - h0)/g: size h0 + g·ρ up to hmax
{% if cover_points %}
Field[3] = Distance;
Field[3].PointsList = {9, 100:{{ cover_points | length + 99 }}};
Field[4] = Threshold;
Field[4].InField = 3;
Field[4].SizeMin = hc;
Field[4].SizeMax = hmax;
Field[4].DistMin = 0;
Field[4].DistMax = {{ cover_ramp_mm }};   // (hmax - hc)/g
Field[5] = Min;
Field[5].FieldsList = {2, 4};
Background Field = 5;
{% else %}
Background Field = 2;
{% endif %}
Mesh.MeshSizeExtendFromBoundary = 0;
Mesh.MeshSizeFromPoints = 0;
Mesh.MeshSizeFromCurvature = 0;
Mesh.Optimize = 1;
Mesh.MshFileVersion = 2.2;
