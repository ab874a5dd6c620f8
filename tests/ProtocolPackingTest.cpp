// The camera pose and object transforms as the master packs them into FRAME and the node
// unpacks them: exact round trips, the documented column-major order, and the same values after
// a trip over the wire.

#include "speculum/protocol/frame_packing.h"
#include "speculum/protocol/wire.h"

#include <gtest/gtest.h>

#include <glm/gtc/matrix_transform.hpp>

#include <cmath>
#include <limits>

namespace speculum::protocol {
namespace {

// Values no rounding could leave alone: the round trip must copy doubles, not convert them.
CameraPose awkwardPose() {
    CameraPose pose;
    pose.position = {0.1, -1.0 / 3.0, std::nextafter(2.0, 3.0)};
    pose.yawDeg = -179.999999999;
    pose.pitchDeg = std::numeric_limits<double>::denorm_min();
    pose.rollDeg = 1e-300;
    return pose;
}

glm::dmat4 distinctMatrix() {
    // Every element different, so any transposition or shifted index shows.
    glm::dmat4 m;
    for (int c = 0; c < 4; ++c) {
        for (int r = 0; r < 4; ++r) {
            m[c][r] = 1.0 / (1.0 + 4.0 * c + r) + 10.0 * c + r;
        }
    }
    return m;
}

void expectSamePose(const CameraPose& a, const CameraPose& b) {
    EXPECT_EQ(a.position.x, b.position.x);
    EXPECT_EQ(a.position.y, b.position.y);
    EXPECT_EQ(a.position.z, b.position.z);
    EXPECT_EQ(a.yawDeg, b.yawDeg);
    EXPECT_EQ(a.pitchDeg, b.pitchDeg);
    EXPECT_EQ(a.rollDeg, b.rollDeg);
}

TEST(ProtocolPackingTest, CameraPoseRoundTripsExactly) {
    const CameraPose pose = awkwardPose();
    const CameraMsg msg = toCameraMsg(pose);
    EXPECT_EQ(msg.position[0], pose.position.x);
    EXPECT_EQ(msg.position[1], pose.position.y);
    EXPECT_EQ(msg.position[2], pose.position.z);
    EXPECT_EQ(msg.yawDeg, pose.yawDeg);
    expectSamePose(cameraPoseOf(msg), pose);
}

TEST(ProtocolPackingTest, MatrixIsColumnMajorAndRoundTripsExactly) {
    const glm::dmat4 m = distinctMatrix();
    const std::array<double, 16> packed = packMatrix(m);
    for (int c = 0; c < 4; ++c) {
        for (int r = 0; r < 4; ++r) {
            EXPECT_EQ(packed[static_cast<std::size_t>(4 * c + r)], m[c][r]) << c << "," << r;
        }
    }
    // A translation lands in elements 12..14, where OpenGL's column-major convention puts it.
    const glm::dmat4 t = glm::translate(glm::dmat4(1.0), glm::dvec3(7.0, 8.0, 9.0));
    const std::array<double, 16> pt = packMatrix(t);
    EXPECT_EQ(pt[12], 7.0);
    EXPECT_EQ(pt[13], 8.0);
    EXPECT_EQ(pt[14], 9.0);
    EXPECT_EQ(unpackMatrix(packed), m);
}

TEST(ProtocolPackingTest, FrameOverTheWireGivesTheSamePoseAndMatrix) {
    FrameMsg frame;
    frame.frameNumber = 42;
    frame.camera = toCameraMsg(awkwardPose());
    frame.transforms.push_back({3, packMatrix(distinctMatrix())});
    auto decoded = decodeMessage(encodeMessage(frame));
    ASSERT_TRUE(decoded) << decoded.error().message;
    const auto& back = std::get<FrameMsg>(decoded.value());
    expectSamePose(cameraPoseOf(back.camera), awkwardPose());
    ASSERT_EQ(back.transforms.size(), 1u);
    EXPECT_EQ(back.transforms[0].objectIndex, 3u);
    EXPECT_EQ(unpackMatrix(back.transforms[0].matrix), distinctMatrix());
}

} // namespace
} // namespace speculum::protocol
