#include "warp_board_model.h"

#include <algorithm>

namespace speculum::test {

using namespace speculum::warpboard;

namespace {

std::uint16_t le16(std::span<const std::uint8_t> b, std::size_t at) {
    return static_cast<std::uint16_t>(b[at] | (b[at + 1] << 8));
}

bool kindValid(std::uint16_t k) {
    return k >= 1 && k <= kTableKindCount;
}

// USB string descriptor: bLength, bDescriptorType 3, UTF-16LE text.
std::vector<std::uint8_t> stringDescriptor(const std::string& s) {
    std::vector<std::uint8_t> d{static_cast<std::uint8_t>(2 + 2 * s.size()), 3};
    for (char c : s) {
        d.push_back(static_cast<std::uint8_t>(c));
        d.push_back(0);
    }
    return d;
}

} // namespace

WarpBoardModel::WarpBoardModel(Config config) : mConfig(std::move(config)) {}

BoardStatus WarpBoardModel::statusLocked() const {
    return mStatus;
}

void WarpBoardModel::failLocked(StatusCode code, std::uint32_t detail) {
    mStatus.code = code;
    mStatus.detail = detail;
    mStatus.state = mStaged.empty() ? BoardState::Idle : BoardState::Staged;
    mReceiving.reset();
}

WarpBoardModel::ControlReply WarpBoardModel::control(std::span<const std::uint8_t> setup,
                                                     std::span<const std::uint8_t> data) {
    std::lock_guard lock(mMutex);
    ControlReply reply;
    if (setup.size() != 8) {
        reply.stall = true;
        return reply;
    }
    const std::uint8_t type = setup[0];
    const std::uint8_t request = setup[1];
    const std::uint16_t value = le16(setup, 2);
    const std::uint16_t length = le16(setup, 6);
    auto in = [&](std::vector<std::uint8_t> bytes) {
        if (bytes.size() > length) {
            bytes.resize(length);
        }
        reply.data = std::move(bytes);
        return reply;
    };
    // Standard GET_DESCRIPTOR(string): libusb reads the serial this way.
    if (type == 0x80 && request == 0x06 && (value >> 8) == 3) {
        const int index = value & 0xFF;
        if (index == 0) {
            return in({4, 3, 0x09, 0x04});
        }
        const std::string text = index == 1   ? "Speculum"
                                 : index == 2 ? "Warp board"
                                 : index == 3 ? mConfig.identify.serial
                                              : "";
        if (text.empty()) {
            reply.stall = true;
            return reply;
        }
        return in(stringDescriptor(text));
    }
    if (type != kRequestTypeIn && type != kRequestTypeOut) {
        reply.stall = true;
        return reply;
    }
    mRequests.push_back(request);
    switch (static_cast<Request>(request)) {
    case Request::Identify:
        return in(encode(mConfig.identify));
    case Request::FirmwareVersion:
        return in(encode(mConfig.firmware));
    case Request::Capabilities: {
        std::vector<std::uint8_t> caps = encode(mConfig.caps);
        caps.resize(std::min(caps.size(), mConfig.capabilitiesReplyBytes));
        return in(std::move(caps));
    }
    case Request::GetStatus:
        return in(encode(statusLocked()));
    case Request::ReadHash: {
        StoredHash h;
        h.kind = static_cast<std::uint8_t>(value);
        if (auto it = mActive.find(static_cast<TableKind>(value)); it != mActive.end()) {
            h.valid = true;
            h.totalBytes = it->second.header.totalBytes;
            h.sha256 = sha256(it->second.bytes);
        }
        return in(encode(h));
    }
    case Request::BeginTable: {
        auto h = decodeTableHeader(data, "model");
        if (!h) {
            failLocked(StatusCode::BadRequest);
            reply.stall = true;
            return reply;
        }
        const Capabilities& c = mConfig.caps;
        const auto kind = static_cast<std::uint16_t>(h->kind);
        if (!kindValid(kind) || !(c.tableKinds & kindBit(h->kind))) {
            failLocked(StatusCode::BadKind, kind);
            reply.stall = true;
            return reply;
        }
        const std::uint64_t expect = std::uint64_t{h->width} * h->height * h->channels * 4;
        if (h->format != TableHeader::kFormatFloat32 || expect != h->totalBytes ||
            h->chunkBytes == 0 || h->chunkBytes > c.maxChunkBytes ||
            h->chunkCount != (h->totalBytes + h->chunkBytes - 1) / h->chunkBytes) {
            failLocked(StatusCode::BadFormat);
            reply.stall = true;
            return reply;
        }
        const bool tooBig = h->totalBytes > c.maxTableBytes ||
                            (h->kind == TableKind::Transfer
                                 ? h->width > c.lutDepth
                                 : h->kind != TableKind::Matrix &&
                                       (h->width > c.maxWidth || h->height > c.maxHeight));
        if (tooBig) {
            failLocked(StatusCode::TooLarge, h->totalBytes);
            reply.stall = true;
            return reply;
        }
        mReceiving = Table{*h, {}};
        mReceiving->bytes.reserve(h->totalBytes);
        mNextChunk = 0;
        mStatus = BoardStatus{
            StatusCode::Ok,    BoardState::Receiving, static_cast<std::uint8_t>(kind), 0, 0,
            mStatus.generation};
        return reply;
    }
    case Request::EndTable: {
        if (!mReceiving || static_cast<std::uint16_t>(mReceiving->header.kind) != value) {
            failLocked(StatusCode::BadSequence);
            reply.stall = true;
            return reply;
        }
        if (mNextChunk != mReceiving->header.chunkCount) {
            failLocked(StatusCode::Incomplete, mNextChunk);
            reply.stall = true;
            return reply;
        }
        if (sha256(mReceiving->bytes) != mReceiving->header.sha256) {
            failLocked(StatusCode::BadHash);
            reply.stall = true;
            return reply;
        }
        mStaged[mReceiving->header.kind] = std::move(*mReceiving);
        mReceiving.reset();
        mStatus.code = StatusCode::Ok;
        mStatus.state = BoardState::Staged;
        return reply;
    }
    case Request::Commit: {
        for (int k = 1; k <= kTableKindCount; ++k) {
            const auto kind = static_cast<TableKind>(k);
            if ((value & kindBit(kind)) && !mStaged.count(kind)) {
                failLocked(StatusCode::NotStaged, static_cast<std::uint32_t>(k));
                reply.stall = true;
                return reply;
            }
        }
        // All or nothing: the checks above ran before anything moved.
        for (int k = 1; k <= kTableKindCount; ++k) {
            const auto kind = static_cast<TableKind>(k);
            if (value & kindBit(kind)) {
                mActive[kind] = std::move(mStaged[kind]);
                mStaged.erase(kind);
            }
        }
        ++mStatus.generation;
        mStatus.code = StatusCode::Ok;
        mStatus.state = mStaged.empty() ? BoardState::Idle : BoardState::Staged;
        return reply;
    }
    case Request::Abort:
        mStaged.clear();
        mReceiving.reset();
        mStatus.code = StatusCode::Ok;
        mStatus.state = BoardState::Idle;
        return reply;
    }
    failLocked(StatusCode::BadRequest, request);
    reply.stall = true;
    return reply;
}

bool WarpBoardModel::bulkOut(std::span<const std::uint8_t> bytes) {
    std::lock_guard lock(mMutex);
    if (mStallAfter == 0) {
        mStallAfter = -1;
        failLocked(StatusCode::Internal);
        return false;
    }
    if (mStallAfter > 0) {
        --mStallAfter;
    }
    std::span<const std::uint8_t> payload;
    bool crcOk = false;
    auto h = decodeChunk(bytes, payload, crcOk, "model");
    if (!h) {
        failLocked(StatusCode::BadFormat);
        return false;
    }
    if (!crcOk) {
        ++mBadCrc;
        failLocked(StatusCode::BadCrc, h->index);
        return false;
    }
    if (!mReceiving || h->kind != mReceiving->header.kind || h->index != mNextChunk) {
        failLocked(StatusCode::BadSequence, h->index);
        return false;
    }
    const TableHeader& t = mReceiving->header;
    const bool last = h->index + 1 == t.chunkCount;
    const std::uint32_t want = last ? t.totalBytes - h->index * t.chunkBytes : t.chunkBytes;
    if (h->payloadBytes != want) {
        failLocked(StatusCode::BadFormat, h->index);
        return false;
    }
    mReceiving->bytes.insert(mReceiving->bytes.end(), payload.begin(), payload.end());
    ++mNextChunk;
    ++mChunksAccepted;
    mStatus.chunksReceived = mNextChunk;
    return true;
}

std::optional<WarpBoardModel::Table> WarpBoardModel::active(TableKind kind) const {
    std::lock_guard lock(mMutex);
    auto it = mActive.find(kind);
    if (it == mActive.end()) {
        return std::nullopt;
    }
    return it->second;
}

std::uint32_t WarpBoardModel::generation() const {
    std::lock_guard lock(mMutex);
    return mStatus.generation;
}

int WarpBoardModel::chunksAccepted() const {
    std::lock_guard lock(mMutex);
    return mChunksAccepted;
}

int WarpBoardModel::badCrcChunks() const {
    std::lock_guard lock(mMutex);
    return mBadCrc;
}

std::vector<std::uint8_t> WarpBoardModel::requests() const {
    std::lock_guard lock(mMutex);
    return mRequests;
}

void WarpBoardModel::stallBulkAfter(int n) {
    std::lock_guard lock(mMutex);
    mStallAfter = n;
}

namespace {

std::vector<std::uint8_t> setupPacket(std::uint8_t type, std::uint8_t request, std::uint16_t value,
                                      std::uint16_t length) {
    return {type,
            request,
            static_cast<std::uint8_t>(value),
            static_cast<std::uint8_t>(value >> 8),
            kInterface,
            0,
            static_cast<std::uint8_t>(length),
            static_cast<std::uint8_t>(length >> 8)};
}

} // namespace

Expected<std::vector<std::uint8_t>>
ModelTransport::controlIn(std::uint8_t request, std::uint16_t value, std::size_t length) {
    if (mGone) {
        return makeError("ModelTransport: the board is gone (unplugged)");
    }
    auto r = mModel->control(
        setupPacket(kRequestTypeIn, request, value, static_cast<std::uint16_t>(length)), {});
    if (r.stall) {
        return makeError("ModelTransport: the board stalled the request");
    }
    return r.data;
}

Status ModelTransport::controlOut(std::uint8_t request, std::uint16_t value,
                                  std::span<const std::uint8_t> data) {
    if (mGone) {
        return makeError("ModelTransport: the board is gone (unplugged)");
    }
    auto r = mModel->control(
        setupPacket(kRequestTypeOut, request, value, static_cast<std::uint16_t>(data.size())),
        data);
    if (r.stall) {
        return makeError("ModelTransport: the board stalled the request");
    }
    return {};
}

Status ModelTransport::bulkOut(std::span<const std::uint8_t> data) {
    if (mUnplugAfter == 0) {
        mGone = true;
    }
    if (mGone) {
        return makeError("ModelTransport: the board is gone (unplugged)");
    }
    if (mUnplugAfter > 0) {
        --mUnplugAfter;
    }
    std::vector<std::uint8_t> bytes(data.begin(), data.end());
    if (mCorruptAt == 0) {
        bytes[bytes.size() / 2] ^= 0x01;
    }
    if (mCorruptAt >= 0) {
        --mCorruptAt;
    }
    if (!mModel->bulkOut(bytes)) {
        return makeError("ModelTransport: the board stalled the bulk endpoint");
    }
    return {};
}

} // namespace speculum::test
