// The studies panel against a real PACS (Debian's Orthanc 1.10 with its DICOMweb plugin): a search
// lists the PACS's study; a study pushed to SurLens's storage node (storescu) while the page is
// open appears in the list without a reload; its series shows a thumbnail the daemon rendered (a
// real image); a click opens it in 3-D with the patient header; the launch link
// (?StudyInstanceUID=…) retrieves a study from the PACS and opens its largest series; an unknown
// study says so.
//
// Orthanc listens on every interface and has no bind option, so this file runs itself again inside
// a private network namespace (`unshare -n`, loopback up), where Orthanc, the daemon and Chromium
// all run, as tests/integration/pacs_query_test.cpp does.

import assert from 'node:assert/strict';
import { execFileSync, spawn, spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { after, before, describe, it } from 'node:test';

import { REPO, openViewer, screenshotDir, sleep, stillDigest, spread, waitFor } from './helpers.mjs';

const SELF = fileURLToPath(import.meta.url);
const ORTHANC = '/usr/sbin/Orthanc';
const DICOMWEB_PLUGIN = '/usr/share/orthanc/plugins/libOrthancDicomWeb.so';
const ORTHANC_HTTP = 8042;
const ORTHANC_DICOM = 4242;
const SURLENS_DICOM = 11112;
const TOKEN = 'studies-e2e-token-7c1d';
const USER = 'surlens';
const PASSWORD = 'e2e orthanc password';
const BASIC = `Basic ${Buffer.from(`${USER}:${PASSWORD}`).toString('base64')}`;

if (process.env.SURLENS_E2E_NETNS !== '1') {
    describe('Studies panel against Orthanc', { timeout: 150000 }, () => {
        it('runs in a private network namespace', () => {
            const probe = spawnSync('unshare', ['-n', 'true']);
            assert.equal(probe.status, 0, `unshare -n needs root or user namespaces: ${probe.stderr}`);
            // The inner runner reports as TAP (NODE_TEST_CONTEXT would make it talk to this one).
            const env = { ...process.env, SURLENS_E2E_NETNS: '1' };
            delete env.NODE_TEST_CONTEXT;
            const r = spawnSync('unshare', ['-n', 'sh', '-c', 'ip link set lo up && exec "$0" --test "$1"',
                process.execPath, SELF], { env, encoding: 'utf8', timeout: 140000 });
            process.stdout.write(r.stdout ?? '');
            assert.equal(r.status, 0, `the test failed inside the namespace:\n${r.stdout}\n${r.stderr}`);
            assert.match(r.stdout, /# fail 0/);
        });
    });
} else {
    inside();
}

// DICOM series written from Colin27 (tests/fixtures/make_dicom_series.py), with the patient and
// study fields a clinical header shows.
function makeSeries(dir) {
    execFileSync('/usr/bin/python3', [path.join(REPO, 'tests/fixtures/make_dicom_series.py'),
        path.join(REPO, 'data'), dir, 'axial', 'two_series', 'oblique'], { stdio: 'pipe' });
    const patch = `
import os, sys, pydicom
for case, fields in [("axial", dict(PatientBirthDate="19700312", PatientSex="F", StudyDate="20240131",
                                    StudyDescription="BRAIN MR")),
                     ("two_series", dict(PatientName="Roe^Richard", PatientID="SURLENS-TEST-0002",
                                         PatientBirthDate="19581102", PatientSex="M",
                                         StudyDate="20240215", StudyDescription="FOLLOW UP"))]:
    folder = os.path.join(sys.argv[1], case)
    for name in sorted(os.listdir(folder)):
        ds = pydicom.dcmread(os.path.join(folder, name))
        for k, v in fields.items():
            setattr(ds, k, v)
        if case == "two_series":
            # Other voxels than the axial case's: the daemon stores a volume by its content, and
            # the same voxels in two studies would be one volume.
            pixels = ds.pixel_array
            ds.PixelData = (pixels + 7).astype(pixels.dtype).tobytes()
        ds.save_as(os.path.join(folder, name))
`;
    execFileSync('/usr/bin/python3', ['-c', patch, dir], { stdio: 'pipe' });
}

async function startOrthanc(dir) {
    fs.mkdirSync(path.join(dir, 'db'), { recursive: true });
    const config = {
        Name: 'SurLensE2E', StorageDirectory: path.join(dir, 'db'), IndexDirectory: path.join(dir, 'db'),
        Plugins: [DICOMWEB_PLUGIN], HttpPort: ORTHANC_HTTP, RemoteAccessAllowed: false,
        AuthenticationEnabled: true, RegisteredUsers: { [USER]: PASSWORD },
        DicomAet: 'ORTHANC', DicomPort: ORTHANC_DICOM, DicomCheckCalledAet: true,
        DicomModalities: { surlens: ['SURLENS', '127.0.0.1', SURLENS_DICOM] },
        DicomWeb: { Enable: true, Root: '/dicom-web/' }, SaveJobs: false,
    };
    fs.writeFileSync(path.join(dir, 'orthanc.json'), JSON.stringify(config));
    const log = fs.openSync(path.join(dir, 'orthanc.log'), 'a');
    const proc = spawn(ORTHANC, [path.join(dir, 'orthanc.json')], {
        env: { ...process.env, TCP_NODELAY: '1' }, stdio: ['ignore', log, log],
    });
    for (let i = 0; i < 300; ++i) {
        try {
            const r = await fetch(`http://127.0.0.1:${ORTHANC_HTTP}/system`, { headers: { Authorization: BASIC } });
            if (r.ok) return proc;
        } catch { /* not up yet */ }
        await sleep(50);
    }
    proc.kill('SIGKILL');
    throw new Error(`Orthanc did not answer within 15 s:\n${fs.readFileSync(path.join(dir, 'orthanc.log'), 'utf8')}`);
}

async function uploadToOrthanc(folder) {
    for (const name of fs.readdirSync(folder).filter((n) => n.endsWith('.dcm'))) {
        const r = await fetch(`http://127.0.0.1:${ORTHANC_HTTP}/instances`, {
            method: 'POST', headers: { Authorization: BASIC, 'Content-Type': 'application/dicom' },
            body: fs.readFileSync(path.join(folder, name)),
        });
        assert.equal(r.status, 200, `upload of ${name}: HTTP ${r.status}`);
    }
}

// The UIDs a fixture case wrote (its .txt expectation names the series).
function uidsOf(folder, file) {
    const out = execFileSync('/usr/bin/python3', ['-c',
        'import sys, pydicom; d = pydicom.dcmread(sys.argv[1], stop_before_pixels=True); ' +
        'print(d.StudyInstanceUID, d.SeriesInstanceUID)', path.join(folder, file)], { encoding: 'utf8' });
    const [study, series] = out.trim().split(/\s+/);
    return { study, series };
}

function inside() {
    const shots = screenshotDir();
    let work;
    let orthanc;
    let viewer;
    let page;
    let axial;
    let twoA;
    let twoB;
    let oblique;

    // The 3-D pane shows a still frame of the volume made of `series`, with something in it.
    async function shows3dOf(series, what) {
        let v;
        try {
            v = await waitFor(page, (uid) => {
                const s = window.__surlens;
                return s.info?.id === s.state.volumeId && s.info?.dicom?.seriesInstanceUid === uid ? s.info : null;
            }, series, 60000, what);
        } catch (err) {
            const seen = await page.evaluate(() => ({
                launch: window.__surlens.launch, progress: window.__surlens.debug.progress,
                shown: window.__surlens.info?.dicom ?? null, error: document.querySelector('#error')?.textContent,
            })).catch(() => ({}));
            err.message += `\npage: ${JSON.stringify(seen)}\n--- daemon log ---\n${viewer.daemon.log.slice(-3000)}`;
            throw err;
        }
        const { digest } = await stillDigest(page, 60000);
        assert.ok(spread(digest) > 60, `the 3-D frame of ${what} is nearly flat`);
        return v;
    }

    describe('Studies panel against Orthanc (inside the namespace)', { timeout: 120000 }, () => {
        before(async () => {
            for (const p of [ORTHANC, DICOMWEB_PLUGIN, '/usr/bin/storescu']) {
                assert.ok(fs.existsSync(p), `${p} is missing (Debian packages orthanc, orthanc-dicomweb, dcmtk)`);
            }
            work = fs.mkdtempSync(path.join(os.tmpdir(), 'surlens-e2e-studies-'));
            const series = path.join(work, 'series');
            makeSeries(series);
            axial = uidsOf(path.join(series, 'axial'), fs.readdirSync(path.join(series, 'axial')).sort()[0]);
            twoA = uidsOf(path.join(series, 'two_series'), 'a000.dcm');
            twoB = uidsOf(path.join(series, 'two_series'), 'b000.dcm');
            oblique = uidsOf(path.join(series, 'oblique'), fs.readdirSync(path.join(series, 'oblique')).sort()[0]);
            orthanc = await startOrthanc(path.join(work, 'orthanc'));
            await uploadToOrthanc(path.join(series, 'two_series'));   // on the PACS only
            await uploadToOrthanc(path.join(series, 'oblique'));      // on the PACS only

            fs.writeFileSync(path.join(work, 'token'), `${TOKEN}\n`);
            fs.writeFileSync(path.join(work, 'credentials'), `basic ${USER}:${PASSWORD}\n`, { mode: 0o600 });
            fs.writeFileSync(path.join(work, 'peers'), `ORTHANC 127.0.0.1 ${ORTHANC_DICOM}\nSTORESCU 127.0.0.1 104\n`);
            viewer = await openViewer({
                name: 'studies', httpPort: 18080, grpcPort: 18081, width: 1280, height: 800, query: `?token=${TOKEN}`,
                extra: ['--token-file', path.join(work, 'token'),
                    '--pacs-dicomweb', `http://127.0.0.1:${ORTHANC_HTTP}/dicom-web`,
                    '--pacs-credentials', path.join(work, 'credentials'),
                    '--dicom-port', String(SURLENS_DICOM), '--dicom-peers', path.join(work, 'peers'),
                    '--dicom-quiet-s', '0.5'],
            });
            ({ page } = viewer);
        });

        after(async () => {
            try {
                await viewer?.close();
            } finally {
                orthanc?.kill('SIGKILL');
                if (work) fs.rmSync(work, { recursive: true, force: true });
            }
        });

        it('searches, hears of a pushed study, shows its thumbnail and opens it in 3-D', async () => {
            await page.click('#studies-button');
            const row = (uid) => `#studies tr.study-row[data-study="${uid}"]`;
            await page.waitForSelector(row(twoA.study), { timeout: 20000 });
            assert.match(await page.textContent(row(twoA.study)), /Roe, Richard/);
            assert.match(await page.textContent(row(twoA.study)), /2024-02-15/);
            assert.equal(await page.$(row(axial.study)), null, 'the axial study is not anywhere yet');

            // Pushed while the page is open: it appears without a reload.
            const t0 = Date.now();
            const sent = spawnSync('storescu', ['-aet', 'STORESCU', '-aec', 'SURLENS', '+sd', '+r', '127.0.0.1',
                String(SURLENS_DICOM), path.join(work, 'series', 'axial')], { env: { ...process.env, TCP_NODELAY: '1' }, encoding: 'utf8' });
            assert.equal(sent.status, 0, sent.stderr);
            await page.waitForSelector(`${row(axial.study)}.fresh`, { timeout: 20000 });
            console.log(`# pushed study listed ${Date.now() - t0} ms after storescu began`);
            const text = await page.textContent(row(axial.study));
            assert.match(text, /Doe, Jane/);
            assert.match(text, /1970-03-12/);
            assert.match(text, /BRAIN MR/);
            const counts = await page.$$eval(`${row(axial.study)} td.num`, (tds) => tds.map((td) => td.textContent));
            assert.deepEqual(counts, ['1', '40'], 'one series of 40 images');

            // Its series, with a thumbnail the daemon rendered.
            await page.click(`${row(axial.study)} .study-toggle`);
            const card = `#studies .series-card[data-series="${axial.series}"]`;
            const t1 = Date.now();
            await page.waitForSelector(`${card}[data-thumb="ready"] img`, { timeout: 20000 });
            console.log(`# thumbnail shown ${Date.now() - t1} ms after the study was expanded`);
            const pixels = await page.$eval(`${card} img`, async (img) => {
                await img.decode();
                const c = document.createElement('canvas');
                c.width = img.naturalWidth;
                c.height = img.naturalHeight;
                const ctx = c.getContext('2d');
                ctx.drawImage(img, 0, 0);
                const d = ctx.getImageData(0, 0, c.width, c.height).data;
                let lo = 255;
                let hi = 0;
                let lit = 0;
                for (let i = 0; i < d.length; i += 4) {
                    lo = Math.min(lo, d[i]);
                    hi = Math.max(hi, d[i]);
                    if (d[i] > 40) lit += 1;
                }
                return { w: c.width, h: c.height, spread: hi - lo, lit: lit / (c.width * c.height) };
            });
            assert.equal(pixels.w, 96);
            assert.equal(pixels.h, 96);
            assert.ok(pixels.spread > 100 && pixels.lit > 0.1, `a blank thumbnail: ${JSON.stringify(pixels)}`);

            // The PACS-only study's series say so rather than retrieving for a picture.
            await page.click(`${row(twoA.study)} .study-toggle`);
            const pacsCard = `#studies .series-card[data-series="${twoB.series}"]`;
            await page.waitForSelector(`${pacsCard}[data-thumb="none"]`, { timeout: 20000 });
            assert.match(await page.textContent(pacsCard), /not retrieved yet/);
            if (shots) await page.screenshot({ path: path.join(shots, 'studies-panel.png') });

            await page.click(card);
            assert.ok(await page.isHidden('#studies'), 'the panel closes to show the series');
            const v = await shows3dOf(axial.series, 'the pushed series');
            assert.equal(Number(v.dims[2]), 40);
            const header = await page.textContent('#patient');
            assert.match(header, /Doe, Jane/);
            assert.match(header, /ID SURLENS-TEST-0001/);
            assert.match(header, /F 53 y/);
            assert.match(header, /Study 2024-01-31/);

            // Hidden for a screenshot, remembered across a reload.
            await page.click('#patient-toggle');
            assert.ok(await page.isHidden('#patient'));
            assert.equal(await page.evaluate(() => window.__surlens.patient), '');
            assert.equal(await page.evaluate(() => localStorage.getItem('surlens-hide-patient')), '1');
            await page.click('#patient-toggle');
            assert.match(await page.textContent('#patient'), /Doe, Jane/);
        });

        it('opens a study from the launch link, retrieving it from the PACS', async () => {
            const t0 = Date.now();
            await page.goto(`${viewer.daemon.url}?token=${TOKEN}&StudyInstanceUID=${twoA.study}`);
            // No series named: the largest image series (40 images, not the 24 of series B).
            const v = await shows3dOf(twoA.series, 'the launched study');
            console.log(`# launch link: retrieved and shown in ${Date.now() - t0} ms`);
            assert.equal(Number(v.dims[2]), 40);
            assert.match(await page.textContent('#patient'), /Roe, Richard · ID SURLENS-TEST-0002 · M 65 y/);

            await page.goto(`${viewer.daemon.url}?token=${TOKEN}&StudyInstanceUID=${twoA.study}&SeriesInstanceUID=${twoB.series}`);
            const b = await shows3dOf(twoB.series, 'the named series');
            assert.equal(Number(b.dims[2]), 24);

            // The view link of what is shown still works beside the launch parameters.
            const link = await page.evaluate(() => window.__surlens.viewLink());
            assert.ok(link.includes(`SeriesInstanceUID=${twoB.series}`) && link.includes('#s='), link);
        });

        it('shows what has arrived while a series comes over a slow link', async () => {
            // The namespace's loopback capped to 2 Mbit/s (tc's token bucket, an Ethernet MTU): the
            // 40 images (964 KB) take about 4 s, as a large CT takes half a minute at 30 Mbit/s.
            const cap = 'ip link set lo mtu 1500 && tc qdisc add dev lo root tbf rate 2mbit burst 16kb latency 400ms';
            execFileSync('sh', ['-c', cap]);
            try {
                await page.goto(`${viewer.daemon.url}?token=${TOKEN}&StudyInstanceUID=${oblique.study}`);
                await waitFor(page, () => (window.__surlens.debug.loadPreviews ?? 0) >= 1, undefined, 60000,
                    'a preview in the 3-D pane while the series arrives');
                if (shots) await page.screenshot({ path: path.join(shots, 'studies-preview.png') });
                const seen = await page.evaluate(() => ({
                    loaded: window.__surlens.info?.dicom?.seriesInstanceUid ?? '',
                    progress: window.__surlens.debug.progress,
                    labels: window.__surlens.shown3dLabels(),
                    digest: window.__surlens.shown3dDigest(),
                }));
                assert.notEqual(seen.loaded, oblique.series, 'the preview came after the volume');
                assert.ok(seen.progress.some((p) => p.preview && p.stage === 'retrieving'), JSON.stringify(seen.progress));
                // The pane shows the preview, labelled as one, and it is a real picture of the head.
                assert.match(seen.labels.join(' | '), /PREVIEW.*\| \d+ of 40 images received/);
                assert.ok(seen.digest && spread(seen.digest) > 40, 'the preview in the 3-D pane is nearly flat');
                await shows3dOf(oblique.series, 'the slowly retrieved series');
            } finally {
                execFileSync('sh', ['-c', 'tc qdisc del dev lo root; ip link set lo mtu 65536']);
            }
        });

        it('says so when the launch link names a study nobody has', async () => {
            await page.goto(`${viewer.daemon.url}?token=${TOKEN}&StudyInstanceUID=1.2.3.4.5.6.7.8.9`);
            await page.waitForSelector('#error:not([hidden])', { timeout: 20000 });
            const text = await page.textContent('#error');
            assert.match(text, /Cannot open the study/);
            assert.match(text, /1\.2\.3\.4\.5\.6\.7\.8\.9/);
        });
    });
}
