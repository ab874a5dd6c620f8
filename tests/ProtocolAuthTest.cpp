#include "speculum/protocol/auth.h"

#include "test_support.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <iomanip>
#include <string>
#include <vector>

namespace speculum::protocol {
namespace {

std::string hex(const Digest& d) {
    std::ostringstream out;
    for (std::uint8_t b : d) {
        out << std::hex << std::setw(2) << std::setfill('0') << static_cast<int>(b);
    }
    return out.str();
}

std::span<const std::uint8_t> bytesOf(const std::string& s) {
    return {reinterpret_cast<const std::uint8_t*>(s.data()), s.size()};
}

std::filesystem::path writeFile(const std::string& name, const std::string& content) {
    auto path = test::outputDir("ProtocolAuth") / name;
    std::ofstream(path, std::ios::binary) << content;
    return path;
}

TEST(ProtocolAuth, Sha256KnownAnswer) {
    EXPECT_EQ(hex(sha256(bytesOf("abc"))),
              "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    EXPECT_EQ(hex(sha256({})), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
}

TEST(ProtocolAuth, HmacSha256Rfc4231Case2) {
    EXPECT_EQ(hex(hmacSha256("Jefe", bytesOf("what do ya want for nothing?"))),
              "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843");
}

TEST(ProtocolAuth, RandomNoncesDiffer) {
    const Nonce a = randomNonce();
    const Nonce b = randomNonce();
    EXPECT_NE(a, b);
    EXPECT_NE(a, Nonce{});
}

TEST(ProtocolAuth, DigestEqual) {
    Digest a = sha256(bytesOf("x"));
    Digest b = a;
    EXPECT_TRUE(digestEqual(a, b));
    b[31] ^= 1;
    EXPECT_FALSE(digestEqual(a, b));
    b = a;
    b[0] ^= 0x80;
    EXPECT_FALSE(digestEqual(a, b));
}

TEST(ProtocolAuth, MacsAreDomainSeparatedAndBindTheNodeId) {
    const std::string secret = "0123456789abcdef-secret";
    Nonce nonce{};
    for (std::size_t i = 0; i < nonce.size(); ++i) {
        nonce[i] = static_cast<std::uint8_t>(i);
    }
    // Same construction spelled out: domain | nonce | node id (little-endian).
    std::string data = "speculum-hello";
    data.append(reinterpret_cast<const char*>(nonce.data()), nonce.size());
    data.append({'\x05', '\x01', '\x00', '\x00'});
    EXPECT_EQ(helloMac(secret, nonce, 0x105), hmacSha256(secret, bytesOf(data)));

    std::string configData = "speculum-config";
    configData.append(reinterpret_cast<const char*>(nonce.data()), nonce.size());
    configData.append({'\xFF', '\xFF', '\xFF', '\xFF'});
    EXPECT_EQ(configMac(secret, nonce, -1), hmacSha256(secret, bytesOf(configData)));

    EXPECT_NE(helloMac(secret, nonce, 3), configMac(secret, nonce, 3));
    EXPECT_NE(helloMac(secret, nonce, 3), helloMac(secret, nonce, 4));
    EXPECT_NE(helloMac(secret, nonce, 3), helloMac(secret + "x", nonce, 3));
    nonce[0] ^= 1;
    EXPECT_NE(helloMac(secret, nonce, 3), helloMac(secret, Nonce{}, 3));
}

TEST(ProtocolAuth, ReadSecretFileTrimsTrailingWhitespace) {
    auto path = writeFile("good.secret", "correct horse battery staple \r\n\n\t ");
    auto secret = readSecretFile(path);
    ASSERT_TRUE(secret) << secret.error().message;
    EXPECT_EQ(*secret, "correct horse battery staple");
}

TEST(ProtocolAuth, ReadSecretFileErrors) {
    const auto missing = test::outputDir("ProtocolAuth") / "does-not-exist.secret";
    auto r = readSecretFile(missing);
    ASSERT_FALSE(r);
    EXPECT_NE(r.error().message.find("readSecretFile"), std::string::npos);
    EXPECT_NE(r.error().message.find(missing.string()), std::string::npos) << r.error().message;
    EXPECT_NE(r.error().message.find("does not exist"), std::string::npos);

    auto empty = readSecretFile(writeFile("empty.secret", ""));
    ASSERT_FALSE(empty);
    EXPECT_NE(empty.error().message.find("is empty"), std::string::npos);
    EXPECT_NE(empty.error().message.find("empty.secret"), std::string::npos);

    auto blank = readSecretFile(writeFile("blank.secret", " \n\n"));
    ASSERT_FALSE(blank);
    EXPECT_NE(blank.error().message.find("is empty"), std::string::npos);

    auto shortSecret = readSecretFile(writeFile("short.secret", "fifteen-bytes!!\n"));
    ASSERT_FALSE(shortSecret);
    EXPECT_NE(shortSecret.error().message.find("has 15 bytes, at least 16"), std::string::npos)
        << shortSecret.error().message;
    EXPECT_NE(shortSecret.error().message.find("short.secret"), std::string::npos);

    EXPECT_TRUE(readSecretFile(writeFile("sixteen.secret", "sixteen-bytes!!!\n")));

    auto dir = readSecretFile(test::outputDir("ProtocolAuth"));
    EXPECT_FALSE(dir);
}

} // namespace
} // namespace speculum::protocol

namespace speculum::protocol {
TEST(ProtocolAuth, ConfigMacBindsTheConfigContent) {
    const std::string secret = "0123456789abcdef0123456789abcdef";
    Nonce nonce{};
    nonce[3] = 7;
    ConfigMsg config;
    config.nodeId = 2;
    config.wallToml = "[wall]\ncolumns = 3\n";
    config.renderToml = "[render]\nregion = \"texel\"\n";
    config.sceneSize = 1804;
    Digest mac = configMac(secret, nonce, config);
    EXPECT_EQ(mac, configMac(secret, nonce, config));
    ConfigMsg altered = config;
    altered.wallToml = "[wall]\ncolumns = 4\n";
    EXPECT_NE(mac, configMac(secret, nonce, altered));
    altered = config;
    altered.renderToml = "[render]\nregion = \"full\"\n";
    EXPECT_NE(mac, configMac(secret, nonce, altered));
    altered = config;
    altered.sceneHash[0] ^= 1;
    EXPECT_NE(mac, configMac(secret, nonce, altered));
    altered = config;
    altered.nodeId = 3;
    EXPECT_NE(mac, configMac(secret, nonce, altered));
    EXPECT_NE(mac, configMac("another-secret-0123456789", nonce, config));
}
} // namespace speculum::protocol
