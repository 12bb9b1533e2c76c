// scripts/setup.sh is the one list of dependencies: every package a test's helper program comes
// from must be named there, and on a machine where setup ran, every helper must be present.
#include "tests/prerequisites.h"

#include <gtest/gtest.h>

#include <fstream>
#include <regex>
#include <set>
#include <string>

namespace surlens::test {
namespace {

// The words of the PACKAGES=( ... ) list and the `PACKAGES+=(...)` additions in setup.sh.
std::set<std::string> SetupPackages() {
    std::ifstream in(std::string(SURLENS_SOURCE_DIR) + "/scripts/setup.sh");
    const std::string text((std::istreambuf_iterator<char>(in)), {});
    std::set<std::string> out;
    const std::regex list(R"(PACKAGES\+?=\(([^)]*)\))");
    for (std::sregex_iterator it(text.begin(), text.end(), list), end; it != end; ++it) {
        const std::string body = (*it)[1];
        const std::regex word(R"([a-z0-9][a-z0-9.+-]*)");
        for (std::sregex_iterator w(body.begin(), body.end(), word); w != end; ++w) {
            out.insert(w->str());
        }
    }
    return out;
}

TEST(Prerequisites, SetupInstallsEveryPackageTheTestsUse) {
    const auto packages = SetupPackages();
    ASSERT_GT(packages.size(), 10u) << "could not read the PACKAGES list of scripts/setup.sh";
    for (const auto& p : kAllPrerequisites) {
        EXPECT_TRUE(packages.count(p.package))
            << "scripts/setup.sh does not install '" << p.package << "', which provides " << p.what
            << " for the tests";
    }
}

TEST(Prerequisites, EveryHelperIsInstalled) {
    for (const auto& p : kAllPrerequisites) {
        const std::string missing = MissingPrerequisite(p);
        EXPECT_TRUE(missing.empty()) << missing;
    }
}

TEST(Prerequisites, AMissingProgramIsNamedWithItsPackage) {
    const Prerequisite ghost{"a program nobody has", "command -v surlens-no-such-tool",
                             "surlens-ghost"};
    const std::string m = MissingPrerequisite(ghost);
    EXPECT_NE(m.find("a program nobody has is missing"), std::string::npos) << m;
    EXPECT_NE(m.find("'surlens-ghost'"), std::string::npos) << m;
}

}  // namespace
}  // namespace surlens::test
