// An Annex B H.264 stream decoded by FFmpeg's command-line tool (scripts/setup.sh installs it),
// as a browser's decoder would read it: every frame, in order, converted to RGB by the colour
// tags in the stream. For the tests of the daemon's H.264 frames (server/h264_stream.h).
#pragma once

#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include "renderer/image.h"

namespace surlens::test {

// The decoded frames of `width` x `height` (opaque); nullopt when ffmpeg fails or its output is
// not a whole number of such frames. The stream goes through a file in `dir`.
inline std::optional<std::vector<Image>> DecodeH264(const std::string& stream, int width,
                                                    int height, const std::filesystem::path& dir) {
    const std::filesystem::path file = dir / ("h264-" + std::to_string(::getpid()) + ".h264");
    {
        std::ofstream out(file, std::ios::binary);
        out.write(stream.data(), static_cast<std::streamsize>(stream.size()));
    }
    FILE* p = popen(("ffmpeg -v error -f h264 -i '" + file.string() +
                     "' -f rawvideo -pix_fmt rgb24 - 2>/dev/null")
                        .c_str(),
                    "r");
    std::string rgb;
    if (p) {
        std::array<char, 1 << 16> buf{};
        std::size_t n = 0;
        while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) rgb.append(buf.data(), n);
    }
    const int status = p ? pclose(p) : -1;
    std::filesystem::remove(file);
    const std::size_t size = static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
    if (status != 0 || size == 0 || rgb.size() % (size * 3) != 0) return std::nullopt;
    std::vector<Image> frames;
    for (std::size_t at = 0; at + size * 3 <= rgb.size(); at += size * 3) {
        Image img(width, height);
        for (std::size_t i = 0; i < size; ++i) {
            for (std::size_t c = 0; c < 3; ++c) {
                img.rgba[i * 4 + c] = static_cast<std::uint8_t>(rgb[at + i * 3 + c]);
            }
            img.rgba[i * 4 + 3] = 255;
        }
        frames.push_back(std::move(img));
    }
    return frames;
}

}  // namespace surlens::test
