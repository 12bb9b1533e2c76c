// The programs and Python modules that tests run, each with the Debian package that provides it.
// scripts/setup.sh is the one list of what a machine needs; prerequisites_test checks that it names
// every package here, and a test that shells out asserts Have({...}) first, so a missing
// package fails with its name instead of with a helper's traceback.
#pragma once

#include <gtest/gtest.h>

#include <cstdlib>
#include <initializer_list>
#include <string>

namespace surlens::test {

struct Prerequisite {
    const char* what;     // what the test needs, as a person would name it
    const char* probe;    // a shell command that exits 0 when it is there
    const char* package;  // the Debian package that provides it
};

inline constexpr Prerequisite kPython{"Python 3", "/usr/bin/python3 -c ''", "python3"};
inline constexpr Prerequisite kNumpy{"numpy", "/usr/bin/python3 -c 'import numpy'",
                                     "python3-numpy"};
inline constexpr Prerequisite kPydicom{"pydicom", "/usr/bin/python3 -c 'import pydicom'",
                                       "python3-pydicom"};
// pydicom decodes JPEG and JPEG 2000 pixel data through Pillow's image plug-ins.
inline constexpr Prerequisite kPillow{
    "Pillow with JPEG and JPEG 2000 (pydicom's image decoder)",
    "/usr/bin/python3 -c 'from PIL import features; import sys; "
    "sys.exit(not (features.check(\"jpg\") and features.check(\"jpg_2000\")))'",
    "python3-pil"};
inline constexpr Prerequisite kVtkPython{"VTK's Python module", "/usr/bin/python3 -c 'import vtk'",
                                         "python3-vtk9"};
inline constexpr Prerequisite kAdmesh{"admesh", "command -v admesh", "admesh"};
inline constexpr Prerequisite kDcmtkTools{"DCMTK's command-line tools (dcmcjpeg, dcmcjpls)",
                                          "command -v dcmcjpeg && command -v dcmcjpls", "dcmtk"};
inline constexpr Prerequisite kOpenssl{"the openssl command", "command -v openssl", "openssl"};
// The DICOM network tools: senders (storescu, echoscu) and DCMTK's own receiver (storescp).
inline constexpr Prerequisite kDcmtkNetwork{
    "DCMTK's network tools (storescu, echoscu, storescp)",
    "command -v storescu && command -v echoscu && command -v storescp", "dcmtk"};
inline constexpr Prerequisite kDcmtkConvert{
    "DCMTK's dcmconv, dcmcrle and dcmdump",
    "command -v dcmconv && command -v dcmcrle && command -v dcmdump", "dcmtk"};
inline constexpr Prerequisite kOrthanc{"Orthanc", "test -x /usr/sbin/Orthanc || command -v Orthanc",
                                       "orthanc"};
// Orthanc binds every interface: its tests run it in a private network namespace; the full-disk
// tests give the daemon a tiny tmpfs in a private mount namespace.
inline constexpr Prerequisite kUnshare{"unshare", "command -v unshare", "util-linux"};
inline constexpr Prerequisite kIproute{"the ip command", "command -v ip", "iproute2"};
inline constexpr Prerequisite kOrthancDicomWeb{
    "Orthanc's DICOMweb plugin", "test -f /usr/share/orthanc/plugins/libOrthancDicomWeb.so",
    "orthanc-dicomweb"};

// FFmpeg's command-line tools read the daemon's movies back: a third party's decoding.
inline constexpr Prerequisite kFfmpeg{"FFmpeg's ffprobe and ffmpeg",
                                      "command -v ffprobe && command -v ffmpeg", "ffmpeg"};

inline constexpr Prerequisite kAllPrerequisites[] = {
    kPython,  kNumpy,      kPydicom, kPillow,          kVtkPython,
    kAdmesh,  kDcmtkTools, kOpenssl, kDcmtkNetwork,    kDcmtkConvert,
    kOrthanc, kUnshare,    kIproute, kOrthancDicomWeb, kFfmpeg,
};

// Empty when `p` is there; otherwise one sentence naming the package to install.
inline std::string MissingPrerequisite(const Prerequisite& p) {
    const std::string cmd = std::string("(") + p.probe + ") >/dev/null 2>&1";
    if (std::system(cmd.c_str()) == 0) return "";
    return std::string(p.what) + " is missing: install the Debian package '" + p.package +
           "' (scripts/setup.sh installs everything the tests need).";
}

// Success when every one is there; otherwise a failure naming each missing package:
//     ASSERT_TRUE(Have({kPython, kPydicom}));
inline ::testing::AssertionResult Have(std::initializer_list<Prerequisite> all) {
    std::string missing;
    for (const auto& p : all) {
        const std::string m = MissingPrerequisite(p);
        if (!m.empty()) missing += (missing.empty() ? "" : " ") + m;
    }
    if (missing.empty()) return ::testing::AssertionSuccess();
    return ::testing::AssertionFailure() << missing;
}

}  // namespace surlens::test
