#pragma once
// Shared-secret authentication. Both sides hold the same secret file; each proves it to the other
// by a MAC over the other side's fresh nonce (see the session in messages.h), so a recorded
// session cannot be replayed and the secret never crosses the wire.

#include "speculum/common/expected.h"
#include "speculum/protocol/messages.h"

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <span>
#include <string>

namespace speculum::protocol {

// Shorter secrets are refused: they are guessable offline from one captured HELLO.
constexpr std::size_t kMinSecretBytes = 16;

Digest sha256(std::span<const std::uint8_t> bytes);
Digest hmacSha256(const std::string& secret, std::span<const std::uint8_t> bytes);
// From the OpenSSL CSPRNG; a failing CSPRNG is not something to carry on from (throws).
Nonce randomNonce();
// Constant time, so a MAC check does not leak how many leading bytes matched.
bool digestEqual(const Digest& a, const Digest& b);

// Reads the secret and strips trailing whitespace (editors add a newline). Fails on a missing or
// unreadable file, an empty secret and one shorter than kMinSecretBytes.
Expected<std::string> readSecretFile(const std::filesystem::path& path);

// HMAC(secret, "speculum-hello" | serverNonce | nodeId as 4 little-endian bytes).
Digest helloMac(const std::string& secret, const Nonce& serverNonce, std::int32_t nodeId);
// HMAC(secret, "speculum-config" | clientNonce | nodeId as 4 little-endian bytes).
Digest configMac(const std::string& secret, const Nonce& clientNonce, std::int32_t nodeId);
// The same bound to what the CONFIG carries: HMAC(secret, configMac(...) | SHA-256 of the wall
// TOML, render TOML, scene hash and size). A man in the middle can then neither impersonate
// the master nor alter the wall, the render settings or the scene it announces.
Digest configMac(const std::string& secret, const Nonce& clientNonce, const ConfigMsg& config);

// The key of one master run, from the secret and the run's session nonce (sent in CONFIG, under
// its MAC): HMAC(secret, "speculum-session" | sessionNonce) as 32 raw bytes. Keys the MACs of
// what nodes exchange through the master, so those cannot be replayed into another run.
std::string sessionKey(const std::string& secret, const Nonce& sessionNonce);
// HMAC(sessionKey, "speculum-env-face" | frame, mirror, face, resolution, format, producer
// (little-endian) | SHA-256 of the texels): binds every field, so a relayed face cannot be
// moved to another frame, mirror, face or producer. `face.mac` itself is not covered.
Digest envFaceMac(const std::string& sessionKey, const EnvFaceMsg& face);

// ---- per-frame authentication of a channel (Channel::enableSessionAuth) ----

// Which end of a connection a key set belongs to; the two directions get different keys, so a
// frame one end sent cannot be reflected back to it.
enum class Role { Master, Node };

struct SessionKeys {
    Digest send;    // tags what this end sends
    Digest receive; // checks what this end receives
};

// Both ends derive the same pair from what the handshake exchanged, mirrored: the master's
// `send` is the node's `receive`. base = HMAC(secret, "speculum-channel" | serverNonce |
// clientNonce | nodeId as 4 little-endian bytes); master->node = HMAC(base, "master->node"),
// node->master = HMAC(base, "node->master"). Fresh nonces on both sides make the keys of every
// connection new, so a frame recorded on one connection fails on any other.
SessionKeys deriveSessionKeys(const std::string& secret, const Nonce& serverNonce,
                              const Nonce& clientNonce, int nodeId, Role role);

// AES-256-GMAC's full 128-bit tag: a forger's chance per try is at most about (blocks of the
// frame) / 2^128, below 2^-105 for the largest (64 MiB) frame, and a failed check closes the
// channel, so there is one try per connection.
constexpr std::size_t kFrameTagBytes = 16;
using FrameTag = std::array<std::uint8_t, kFrameTagBytes>;

// AES-256-GMAC(key, IV = sequence as 8 little-endian bytes | 4 zero bytes, header | payload).
// The sequence is the frame's number in its direction; it is never sent, both ends count, and
// it never repeats under one key (keys are per connection and direction), as GMAC requires.
FrameTag frameTag(const Digest& key, std::uint64_t sequence, std::span<const std::uint8_t> header,
                  std::span<const std::uint8_t> payload);
// Constant time.
bool frameTagEqual(const FrameTag& a, const FrameTag& b);

} // namespace speculum::protocol
