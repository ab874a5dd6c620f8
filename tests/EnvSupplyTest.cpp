// Who renders which face under broadcast and split, for any node count (env_supply.h): every
// face has exactly one producer among the nodes, node 0 makes all of them under broadcast, and
// split spreads them f mod N (more than six nodes: the extra ones render nothing).
#include "env_supply.h"

#include "speculum/common/check.h"

#include <gtest/gtest.h>

using namespace speculum;
using display::EnvStrategy;
using node::EnvSupply;

TEST(EnvSupplyTest, BroadcastFacesAllComeFromNodeZero) {
    for (int n : {1, 2, 6, 9}) {
        for (int f = 0; f < 6; ++f) {
            EXPECT_EQ(EnvSupply::producerOf(EnvStrategy::Broadcast, f, n), 0);
        }
    }
}

TEST(EnvSupplyTest, SplitSpreadsFacesOverTheNodes) {
    for (int n = 1; n <= 9; ++n) {
        std::vector<int> faces(static_cast<size_t>(n), 0);
        for (int f = 0; f < 6; ++f) {
            const int p = EnvSupply::producerOf(EnvStrategy::Split, f, n);
            ASSERT_GE(p, 0);
            ASSERT_LT(p, n);
            EXPECT_EQ(p, f % n);
            ++faces[static_cast<size_t>(p)];
        }
        for (int id = 0; id < n; ++id) {
            // Six faces over n nodes: ceil or floor of 6/n each, none beyond the sixth node.
            const int share = faces[static_cast<size_t>(id)];
            EXPECT_TRUE(id < 6 ? (share == 6 / n || share == (6 + n - 1) / n) : share == 0)
                << n << " nodes, node " << id << " renders " << share;
        }
    }
}

TEST(EnvSupplyTest, OnlyExchangingStrategiesHaveProducers) {
    EXPECT_THROW((void)EnvSupply::producerOf(EnvStrategy::Local, 0, 6), ContractViolation);
    EXPECT_THROW((void)EnvSupply::producerOf(EnvStrategy::Region, 0, 6), ContractViolation);
}
