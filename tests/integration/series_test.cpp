// A folder with several DICOM series (pydicom's test files: CT, MR, NM, an RT dose grid, ...):
// ListSeries offers every one for a chooser, the default load is an image series rather than the
// dose grid, and a named series loads that series. Over gRPC and the WebSocket.
#include <gtest/gtest.h>

#include "tests/integration/harness.h"

namespace surlens::itest {
namespace {

std::string TestName() { return ::testing::UnitTest::GetInstance()->current_test_info()->name(); }

TEST(Series, MixedFolderIsOfferedSeriesBySeries) {
    DaemonOptions o;
    o.args = {"--no-demo"};
    Daemon d(TestName(), o);
    auto stub = d.Volumes();
    pb::ListSeriesRequest req;
    req.set_path("pydicom");
    pb::ListSeriesResponse list;
    const grpc::Status s = stub->ListSeries(Ctx(60s).get(), req, &list);
    ASSERT_TRUE(s.ok()) << s.error_message();
    ASSERT_GT(list.series_size(), 5);
    const pb::DicomSeriesInfo& first = list.series(0);
    EXPECT_TRUE(first.preferred());
    EXPECT_NE(first.modality(), "RTDOSE");
    ASSERT_EQ(first.dims_size(), 3);
    const pb::DicomSeriesInfo* dose = nullptr;
    for (const auto& series : list.series()) {
        if (series.modality() == "RTDOSE" && series.loadable()) dose = &series;
        EXPECT_TRUE(series.loadable() || !series.problem().empty()) << series.series_uid();
        EXPECT_EQ(series.problem().find(DataDir().string()), std::string::npos) << series.problem();
    }
    ASSERT_NE(dose, nullptr);

    // Loading the folder takes the preferred series, and says the others were skipped.
    const pb::VolumeInfo folder = LoadOrDie(*stub, "pydicom");
    EXPECT_EQ(folder.modality(), first.modality());
    for (int a = 0; a < 3; ++a) EXPECT_EQ(folder.dims(a), first.dims(a));
    bool named_others = false;
    for (const auto& w : folder.warnings()) named_others |= w.find("skipped series") == 0;
    EXPECT_TRUE(named_others);
    // The dose grid loads when named.
    pb::LoadVolumeRequest load;
    load.set_path("pydicom");
    load.set_series_uid(dose->series_uid());
    pb::VolumeInfo grid;
    const grpc::Status ls = stub->LoadVolume(Ctx(60s).get(), load, &grid);
    ASSERT_TRUE(ls.ok()) << ls.error_message();
    EXPECT_EQ(grid.modality(), "RTDOSE");
    for (int a = 0; a < 3; ++a) EXPECT_EQ(grid.dims(a), dose->dims(a));

    // Outside the data roots: NOT_FOUND, as for a load.
    req.set_path("../../etc");
    pb::ListSeriesResponse none;
    EXPECT_EQ(stub->ListSeries(Ctx().get(), req, &none).error_code(), grpc::StatusCode::NOT_FOUND);

    // The same list over the WebSocket.
    WsClient ws;
    std::string err;
    ASSERT_TRUE(ws.Connect(d.http_port(), "", "", &err)) << err;
    ws.SendText(R"({"listSeries": {"path": "pydicom"}})");
    std::optional<pb::ServerMessage> answer;
    for (int n = 0; n < 20 && !answer; ++n) {
        auto m = ws.Read(30s);
        ASSERT_TRUE(m) << "no answer to listSeries";
        auto sm = ParseServerMessage(m->data);
        if (sm && sm->has_series()) answer = sm;
        ASSERT_FALSE(sm && sm->has_error()) << sm->error().message();
    }
    ASSERT_EQ(answer->series().series_size(), list.series_size());
    EXPECT_EQ(answer->series().series(0).series_uid(), first.series_uid());
}

}  // namespace
}  // namespace surlens::itest
