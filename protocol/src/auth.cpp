#include "speculum/common/bounded_read.h"
#include "speculum/protocol/auth.h"

#include <openssl/core_names.h>
#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <openssl/hmac.h>
#include <openssl/rand.h>
#include <openssl/sha.h>

#include <algorithm>
#include <fstream>
#include <iterator>
#include <string_view>
#include <system_error>
#include <vector>

namespace speculum::protocol {

namespace {

Digest domainMac(const std::string& secret, std::string_view domain, const Nonce& nonce,
                 std::int32_t nodeId) {
    std::vector<std::uint8_t> data(domain.begin(), domain.end());
    data.insert(data.end(), nonce.begin(), nonce.end());
    const auto id = static_cast<std::uint32_t>(nodeId);
    for (int i = 0; i < 4; ++i) {
        data.push_back(static_cast<std::uint8_t>(id >> (8 * i)));
    }
    return hmacSha256(secret, data);
}

} // namespace

Digest sha256(std::span<const std::uint8_t> bytes) {
    Digest out{};
    SPECULUM_CHECK(SHA256(bytes.data(), bytes.size(), out.data()) != nullptr) << "SHA256 failed";
    return out;
}

Digest hmacSha256(const std::string& secret, std::span<const std::uint8_t> bytes) {
    Digest out{};
    unsigned int length = 0;
    // A one-byte dummy keeps the key pointer non-null for an empty secret.
    static const unsigned char kEmpty = 0;
    const void* key = secret.empty() ? static_cast<const void*>(&kEmpty) : secret.data();
    const unsigned char* result = HMAC(EVP_sha256(), key, static_cast<int>(secret.size()),
                                       bytes.data(), bytes.size(), out.data(), &length);
    SPECULUM_CHECK(result != nullptr && length == out.size()) << "HMAC-SHA-256 failed";
    return out;
}

Nonce randomNonce() {
    Nonce nonce{};
    SPECULUM_CHECK(RAND_bytes(nonce.data(), static_cast<int>(nonce.size())) == 1)
        << "RAND_bytes failed";
    return nonce;
}

bool digestEqual(const Digest& a, const Digest& b) {
    return CRYPTO_memcmp(a.data(), b.data(), a.size()) == 0;
}

Expected<std::string> readSecretFile(const std::filesystem::path& path) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
        return makeError("readSecretFile: secret file " + path.string() +
                         " does not exist or is not a regular file");
    }
    // A secret is a line of text; a wrong path (a log, /dev/zero) must not be read whole.
    Expected<std::string> read = readFileBounded(path, 64 << 10, "readSecretFile", "secret file");
    SPECULUM_TRY(read);
    std::string secret = std::move(*read);
    while (!secret.empty() &&
           (secret.back() == '\n' || secret.back() == '\r' || secret.back() == ' ' ||
            secret.back() == '\t' || secret.back() == '\v' || secret.back() == '\f')) {
        secret.pop_back();
    }
    if (secret.empty()) {
        return makeError("readSecretFile: secret file " + path.string() + " is empty");
    }
    if (secret.size() < kMinSecretBytes) {
        return makeError("readSecretFile: secret in " + path.string() + " has " +
                         std::to_string(secret.size()) + " bytes, at least " +
                         std::to_string(kMinSecretBytes) + " are required");
    }
    return secret;
}

Digest helloMac(const std::string& secret, const Nonce& serverNonce, std::int32_t nodeId) {
    return domainMac(secret, "speculum-hello", serverNonce, nodeId);
}

Digest configMac(const std::string& secret, const Nonce& clientNonce, std::int32_t nodeId) {
    return domainMac(secret, "speculum-config", clientNonce, nodeId);
}

Digest configMac(const std::string& secret, const Nonce& clientNonce, const ConfigMsg& config) {
    std::vector<std::uint8_t> content;
    auto appendString = [&](const std::string& s) {
        // Length-prefixed, so moving bytes between the two strings changes the digest.
        for (int i = 0; i < 8; ++i) {
            content.push_back(
                static_cast<std::uint8_t>(static_cast<std::uint64_t>(s.size()) >> (8 * i)));
        }
        content.insert(content.end(), s.begin(), s.end());
    };
    appendString(config.wallToml);
    appendString(config.renderToml);
    content.insert(content.end(), config.sessionNonce.begin(), config.sessionNonce.end());
    content.insert(content.end(), config.sceneHash.begin(), config.sceneHash.end());
    for (int i = 0; i < 8; ++i) {
        content.push_back(static_cast<std::uint8_t>(config.sceneSize >> (8 * i)));
    }
    Digest contentDigest = sha256(content);
    Digest base = configMac(secret, clientNonce, config.nodeId);
    std::vector<std::uint8_t> bound(base.begin(), base.end());
    bound.insert(bound.end(), contentDigest.begin(), contentDigest.end());
    return hmacSha256(secret, bound);
}

std::string sessionKey(const std::string& secret, const Nonce& sessionNonce) {
    constexpr std::string_view kDomain = "speculum-session";
    std::vector<std::uint8_t> data(kDomain.begin(), kDomain.end());
    data.insert(data.end(), sessionNonce.begin(), sessionNonce.end());
    const Digest key = hmacSha256(secret, data);
    return std::string(key.begin(), key.end());
}

Digest envFaceMac(const std::string& sessionKey, const EnvFaceMsg& face) {
    constexpr std::string_view kDomain = "speculum-env-face";
    std::vector<std::uint8_t> data(kDomain.begin(), kDomain.end());
    auto put = [&](std::uint64_t v, int bytes) {
        for (int i = 0; i < bytes; ++i) {
            data.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
        }
    };
    put(face.frameNumber, 8);
    put(face.mirror, 4);
    put(face.face, 4);
    put(face.resolution, 4);
    put(static_cast<std::uint8_t>(face.format), 1);
    put(static_cast<std::uint32_t>(face.producer), 4);
    const Digest texels = sha256(face.texels);
    data.insert(data.end(), texels.begin(), texels.end());
    return hmacSha256(sessionKey, data);
}

SessionKeys deriveSessionKeys(const std::string& secret, const Nonce& serverNonce,
                              const Nonce& clientNonce, int nodeId, Role role) {
    constexpr std::string_view kDomain = "speculum-channel";
    std::vector<std::uint8_t> data(kDomain.begin(), kDomain.end());
    data.insert(data.end(), serverNonce.begin(), serverNonce.end());
    data.insert(data.end(), clientNonce.begin(), clientNonce.end());
    const auto id = static_cast<std::uint32_t>(nodeId);
    for (int i = 0; i < 4; ++i) {
        data.push_back(static_cast<std::uint8_t>(id >> (8 * i)));
    }
    const Digest base = hmacSha256(secret, data);
    const std::string baseKey(base.begin(), base.end());
    auto directional = [&](std::string_view label) {
        return hmacSha256(
            baseKey, std::span(reinterpret_cast<const std::uint8_t*>(label.data()), label.size()));
    };
    const Digest masterToNode = directional("master->node");
    const Digest nodeToMaster = directional("node->master");
    if (role == Role::Master) {
        return SessionKeys{masterToNode, nodeToMaster};
    }
    return SessionKeys{nodeToMaster, masterToNode};
}

namespace {

// One fetch per process: EVP_MAC_fetch looks the algorithm up in the provider tables.
EVP_MAC* gmacAlgorithm() {
    static EVP_MAC* mac = EVP_MAC_fetch(nullptr, "GMAC", nullptr);
    SPECULUM_CHECK(mac != nullptr) << "EVP_MAC_fetch(GMAC) failed";
    return mac;
}

} // namespace

FrameTag frameTag(const Digest& key, std::uint64_t sequence, std::span<const std::uint8_t> header,
                  std::span<const std::uint8_t> payload) {
    // AES-256-GMAC: the direction key is a fresh 256-bit key for every connection, and the
    // sequence number, which counts that direction's frames and never repeats under it, is
    // the 96-bit IV (little-endian, zero-padded), the one thing GMAC asks of its caller. A
    // cube face or a tile is authenticated at ~6.6 GB/s where HMAC-SHA-256 ran at ~1.4 GB/s
    // on this machine (AES-NI and PCLMULQDQ), and the master relays every face five times.
    // Incremental, so a 64 MiB TILE is not copied to put the header in front of it.
    EVP_MAC_CTX* ctx = EVP_MAC_CTX_new(gmacAlgorithm());
    SPECULUM_CHECK(ctx != nullptr) << "EVP_MAC_CTX_new failed";
    char cipherName[] = "AES-256-GCM";
    std::array<std::uint8_t, 12> iv{};
    for (int i = 0; i < 8; ++i) {
        iv[static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(sequence >> (8 * i));
    }
    const OSSL_PARAM params[] = {
        OSSL_PARAM_construct_utf8_string(OSSL_MAC_PARAM_CIPHER, cipherName, 0),
        OSSL_PARAM_construct_octet_string(OSSL_MAC_PARAM_IV, iv.data(), iv.size()),
        OSSL_PARAM_construct_end()};
    FrameTag tag{};
    std::size_t length = 0;
    const bool ok = EVP_MAC_init(ctx, key.data(), key.size(), params) == 1 &&
                    EVP_MAC_update(ctx, header.data(), header.size()) == 1 &&
                    (payload.empty() || EVP_MAC_update(ctx, payload.data(), payload.size()) == 1) &&
                    EVP_MAC_final(ctx, tag.data(), &length, tag.size()) == 1;
    EVP_MAC_CTX_free(ctx);
    SPECULUM_CHECK(ok && length == tag.size()) << "frameTag: AES-256-GMAC failed";
    return tag;
}

bool frameTagEqual(const FrameTag& a, const FrameTag& b) {
    return CRYPTO_memcmp(a.data(), b.data(), a.size()) == 0;
}

} // namespace speculum::protocol
