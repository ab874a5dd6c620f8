#version 450 core
// The mirrors' depth in the opaque pass (colour writes masked off): the depth buffer becomes the
// tile's final visibility, which the region pass tests against, at the cost of rasterisation
// alone.
void main() {
}
