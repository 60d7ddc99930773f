# A triangle mesh of the fused body, compact enough to travel at camera rate.

std_msgs/Header header         # same stamp and frame as the FusedBody it was made from
string topology_id             # identifies the face set (e.g. "smplx-10475" or "embedded-<hash>")
uint32 num_vertices
float32[] vertices             # (num_vertices, 3) row-major x, y, z in metres, header.frame_id
uint32[] faces                 # (num_faces, 3) row-major vertex indices, counter-clockwise outward
