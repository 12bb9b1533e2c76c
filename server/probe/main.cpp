// surlens-probe: a deployment's smoke test from outside. Connects to a daemon's gRPC port, waits
// for a volume to be listed (the demo loads at start-up), renders one still frame of it and writes
// the image: what an operator runs after `podman run` or a Kubernetes roll-out to see that the
// daemon really renders, not only that /healthz answers. With --movie, it also exports a rotation
// movie of that volume (RenderService.ExportMovie: every frame rendered, then H.264 in MP4) at
// the same size and writes it: the encoder is there and the long-job pool works. Exit status 0 on
// a frame (and a movie), 1 otherwise.
//
//   surlens-probe --grpc HOST:PORT [--token-file F] [--wait-s S] [--size N] [--out frame.png]
//                 [--movie FILE.mp4 [--frames N]]
#include <grpcpp/grpcpp.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <string>
#include <thread>

#include "surlens/v1/surlens.grpc.pb.h"

namespace pb = surlens::v1;

namespace {

int Usage(const char* why) {
    std::cerr << "surlens-probe: " << why
              << "\nusage: surlens-probe --grpc HOST:PORT [--token-file F] [--wait-s S] "
                 "[--size N] [--out frame.png] [--movie FILE.mp4 [--frames N]]\n";
    return 2;
}

std::string ReadToken(const std::string& path) {
    std::ifstream f(path);
    std::string t;
    std::getline(f, t);
    while (!t.empty() && (t.back() == '\r' || t.back() == ' ')) t.pop_back();
    return t;
}

}  // namespace

int main(int argc, char** argv) {
    std::string target, token, out, movie;
    double wait_s = 30;
    int size = 256, frames = 72;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        auto value = [&]() -> std::string { return i + 1 < argc ? argv[++i] : ""; };
        if (a == "--grpc") {
            target = value();
        } else if (a == "--token-file") {
            token = ReadToken(value());
        } else if (a == "--wait-s") {
            wait_s = std::atof(value().c_str());
        } else if (a == "--size") {
            size = std::atoi(value().c_str());
        } else if (a == "--out") {
            out = value();
        } else if (a == "--movie") {
            movie = value();
        } else if (a == "--frames") {
            frames = std::atoi(value().c_str());
        } else {
            return Usage(("unknown argument " + a).c_str());
        }
    }
    if (target.empty()) return Usage("give --grpc HOST:PORT");
    if (size < 16 || size > 4096) return Usage("--size: 16..4096");
    if (frames < 2 || frames > 720) return Usage("--frames: 2..720");

    auto channel = grpc::CreateChannel(target, grpc::InsecureChannelCredentials());
    auto volumes = pb::VolumeService::NewStub(channel);
    auto renders = pb::RenderService::NewStub(channel);
    auto context = [&](int seconds) {
        auto c = std::make_unique<grpc::ClientContext>();
        c->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(seconds));
        if (!token.empty()) c->AddMetadata("authorization", "Bearer " + token);
        return c;
    };

    const auto t0 = std::chrono::steady_clock::now();
    const auto deadline = t0 + std::chrono::duration<double>(wait_s);
    pb::ListVolumesResponse list;
    grpc::Status st;
    for (;;) {
        list.Clear();
        st = volumes->ListVolumes(context(10).get(), {}, &list);
        if (st.ok() && list.volumes_size() > 0) break;
        if (std::chrono::steady_clock::now() > deadline) {
            std::cerr << "surlens-probe: no volume listed by " << target << " within " << wait_s
                      << " s (" << (st.ok() ? "the list is empty" : st.error_message()) << ")\n";
            return 1;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
    const pb::VolumeInfo& v = list.volumes(0);

    pb::RenderRequest req;
    pb::Scene* scene = req.mutable_scene();
    scene->set_volume_id(v.id());
    scene->set_width(size);
    scene->set_height(size);
    scene->mutable_settings()->set_quality(pb::QUALITY_STILL);
    scene->mutable_settings()->set_format(pb::IMAGE_FORMAT_PNG);
    pb::Frame f;
    st = renders->Render(context(60).get(), req, &f);
    if (!st.ok()) {
        std::cerr << "surlens-probe: Render failed: " << st.error_message() << "\n";
        return 1;
    }
    if (f.image().empty() || f.width() != size || f.height() != size) {
        std::cerr << "surlens-probe: the frame is empty or of the wrong size\n";
        return 1;
    }
    if (!out.empty()) {
        std::ofstream(out, std::ios::binary) << f.image();
    }
    std::cout << "surlens-probe: " << target << ": volume " << v.id().substr(0, 12) << " ("
              << v.name() << ", " << v.dims(0) << "x" << v.dims(1) << "x" << v.dims(2)
              << "): frame " << f.width() << "x" << f.height() << ", " << f.image().size()
              << " bytes, render " << f.stats().render_ms() << " ms on " << f.stats().backend()
              << (out.empty() ? "" : ", written to " + out) << "\n";
    if (movie.empty()) return 0;

    pb::MovieRequest mreq;
    *mreq.mutable_scene() = req.scene();
    mreq.set_frames(frames);
    auto mctx = context(600);
    auto reader = renders->ExportMovie(mctx.get(), mreq);
    pb::MovieChunk c, head;
    std::string file;
    while (reader->Read(&c)) {
        if (!c.file_name().empty()) head = c;
        file += c.data();
    }
    st = reader->Finish();
    if (!st.ok()) {
        std::cerr << "surlens-probe: ExportMovie failed: " << st.error_message() << "\n";
        return 1;
    }
    if (file.size() != head.bytes() || file.size() < 12 || file.compare(4, 4, "ftyp") != 0) {
        std::cerr << "surlens-probe: the movie is not a whole MP4 file\n";
        return 1;
    }
    std::ofstream(movie, std::ios::binary) << file;
    std::cout << "surlens-probe: movie " << head.frames() << " frames " << head.width() << "x"
              << head.height() << " at " << head.fps() << " fps, " << file.size() << " bytes ("
              << head.encoder() << ") in " << head.ms() << " ms, written to " << movie << "\n";
    return 0;
}
