// Colin27 (data/mricron/ch2.nii.gz) read here, independently of the NIfTI reader, for the other
// readers' tests: they convert it into their formats and compare voxel for voxel.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <vector>

#include "renderer/io/source.h"
#include "renderer/volume.h"
#include "tests/test_util.h"

namespace surlens::test {

struct Ch2 {
    Dims3 dims{0, 0, 0};
    std::vector<std::uint8_t> voxels;
    std::size_t Plane() const { return static_cast<std::size_t>(dims[0] * dims[1]); }
    const std::uint8_t* Slice(std::int64_t k) const {
        return voxels.data() + static_cast<std::size_t>(k) * Plane();
    }
};

// Parses the 348-byte NIfTI-1 header itself; read once per test process.
inline const Ch2& LoadCh2() {
    static const Ch2 c = [] {
        auto src = io::ByteSource::Open(DataPath("mricron/ch2.nii.gz"));
        std::uint8_t hdr[352];
        src->ReadExact(hdr, sizeof(hdr), "header");
        std::int32_t sizeof_hdr = 0;
        std::memcpy(&sizeof_hdr, hdr, 4);
        EXPECT_EQ(sizeof_hdr, 348);
        std::int16_t dim[8], datatype = 0;
        std::memcpy(dim, hdr + 40, sizeof(dim));
        std::memcpy(&datatype, hdr + 70, 2);
        float vox_offset = 0;
        std::memcpy(&vox_offset, hdr + 108, 4);
        EXPECT_EQ(datatype, 2);  // uint8
        Ch2 r;
        r.dims = {dim[1], dim[2], dim[3]};
        src->Skip(static_cast<std::uint64_t>(vox_offset) - sizeof(hdr), "extension");
        r.voxels = src->ReadVoxels(static_cast<std::uint64_t>(dim[1] * dim[2] * dim[3]));
        return r;
    }();
    return c;
}

}  // namespace surlens::test
