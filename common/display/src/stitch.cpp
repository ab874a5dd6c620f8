#include "speculum/display/stitch.h"

#include "speculum/common/color.h"

#include <algorithm>
#include <array>
#include <cmath>

namespace speculum::display {

namespace {

// Ramp for pixel `i` of a tile `size` wide whose first `lead` and last `trail` pixels overlap
// neighbours. Smoothstep keeps the blend C1, so no visible kink at the overlap's edges; the
// leading ramp of one tile and the trailing ramp of its neighbour are s and 1 - s at the same
// wall pixel.
float ramp(int i, int size, int lead, int trail) {
    auto smooth = [](double t) { return t * t * (3.0 - 2.0 * t); };
    double w = 1.0;
    if (lead > 0 && i < lead) {
        w = smooth((i + 0.5) / lead);
    } else if (trail > 0 && i >= size - trail) {
        w = 1.0 - smooth((i - (size - trail) + 0.5) / trail);
    }
    return static_cast<float>(w);
}

} // namespace

std::vector<float> tileBlendWeights(const WallConfig& wall, int tileId) {
    SPECULUM_CHECK(tileId >= 0 && tileId < wall.nodeCount())
        << "tileBlendWeights: tile " << tileId << " of " << wall.nodeCount();
    int col = tileId % wall.columns;
    int row = tileId / wall.columns;
    int left = col > 0 ? wall.overlapX : 0;
    int right = col + 1 < wall.columns ? wall.overlapX : 0;
    int top = row > 0 ? wall.overlapY : 0;
    int bottom = row + 1 < wall.rows ? wall.overlapY : 0;
    std::vector<float> wx(static_cast<size_t>(wall.tileWidth));
    std::vector<float> wy(static_cast<size_t>(wall.tileHeight));
    for (int x = 0; x < wall.tileWidth; ++x) {
        wx[static_cast<size_t>(x)] = ramp(x, wall.tileWidth, left, right);
    }
    for (int y = 0; y < wall.tileHeight; ++y) {
        wy[static_cast<size_t>(y)] = ramp(y, wall.tileHeight, top, bottom);
    }
    std::vector<float> w(static_cast<size_t>(wall.tileWidth) * wall.tileHeight);
    for (int y = 0; y < wall.tileHeight; ++y) {
        for (int x = 0; x < wall.tileWidth; ++x) {
            w[static_cast<size_t>(y) * wall.tileWidth + x] =
                wx[static_cast<size_t>(x)] * wy[static_cast<size_t>(y)];
        }
    }
    return w;
}

ImageRGBA8 stitchWall(const WallConfig& wall, const std::vector<ImageRGBA8>& tiles) {
    SPECULUM_CHECK(static_cast<int>(tiles.size()) == wall.nodeCount())
        << "stitchWall: " << tiles.size() << " tiles for " << wall.nodeCount() << " nodes";
    const int width = wall.totalWidth();
    const int height = wall.totalHeight();
    std::vector<double> accum(static_cast<size_t>(width) * height * 3, 0.0);
    std::vector<double> weightSum(static_cast<size_t>(width) * height, 0.0);
    const std::array<float, 256>& toLinear = srgb8ToLinearTable();
    for (int id = 0; id < wall.nodeCount(); ++id) {
        const ImageRGBA8& tile = tiles[static_cast<size_t>(id)];
        SPECULUM_CHECK(tile.width == wall.tileWidth && tile.height == wall.tileHeight)
            << "stitchWall: tile " << id << " is " << tile.width << "x" << tile.height
            << ", expected " << wall.tileWidth << "x" << wall.tileHeight;
        std::vector<float> w = tileBlendWeights(wall, id);
        PixelRect r = wall.tileRect(id);
        for (int y = 0; y < tile.height; ++y) {
            for (int x = 0; x < tile.width; ++x) {
                size_t wi = static_cast<size_t>(y + r.y) * width + (x + r.x);
                double wt = w[static_cast<size_t>(y) * tile.width + x];
                const std::uint8_t* p = tile.at(x, y);
                for (size_t c = 0; c < 3; ++c) {
                    accum[wi * 3 + c] += wt * toLinear[p[c]];
                }
                weightSum[wi] += wt;
            }
        }
    }
    ImageRGBA8 out;
    out.width = width;
    out.height = height;
    out.pixels.assign(static_cast<size_t>(width) * height * 4, 255);
    // Weights are products of ramps sampled at pixel centres, so each covered pixel's sum is
    // at least ~1/(4 * overlap^2) > 0; below this something is uncovered and stays black.
    constexpr double kMinWeight = 1e-12;
    for (size_t i = 0; i < weightSum.size(); ++i) {
        for (size_t c = 0; c < 3; ++c) {
            out.pixels[i * 4 + c] =
                weightSum[i] > kMinWeight ? srgb8FromLinear(accum[i * 3 + c] / weightSum[i]) : 0;
        }
    }
    return out;
}

} // namespace speculum::display
