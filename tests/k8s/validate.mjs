// Validates deploy/kubernetes offline (no cluster): every kustomization (the base and its
// overlays) is assembled as kustomize would for what these files use (resources, namespace,
// JSON 6902 patches), each object is checked against the Kubernetes API schemas
// (npm kubernetes-models), and the references between objects and to the daemon are checked:
// selectors that select the pods, ports and volumes that exist, the HPA's metric among the
// daemon's /metrics names, flags and SURLENS_* variables the daemon knows.
//
//     node tests/k8s/validate.mjs            (CTest Kubernetes.ManifestsValidate)
//
// It first shows it can fail: a manifest with a wrong field type must be refused.
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import YAML from 'yaml';

const REPO = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..', '..');
const BASE = path.join(REPO, 'deploy', 'kubernetes');
const problems = [];
const problem = (where, what) => problems.push(`${where}: ${what}`);

function readDocs(file) {
    return YAML.parseAllDocuments(fs.readFileSync(file, 'utf8')).map((d) => {
        if (d.errors.length) throw new Error(`${file}: ${d.errors[0].message}`);
        return d.toJS();
    }).filter(Boolean);
}

function pointer(obj, p) {
    const keys = p.split('/').slice(1).map((k) => k.replace(/~1/g, '/').replace(/~0/g, '~'));
    const last = keys.pop();
    let parent = obj;
    for (const k of keys) {
        if (parent == null || !(k in parent)) return null;
        parent = parent[Array.isArray(parent) ? Number(k) : k];
    }
    return parent == null ? null : { parent, key: Array.isArray(parent) && last !== '-' ? Number(last) : last };
}

function applyPatch(obj, ops, where) {
    for (const op of ops) {
        const at = pointer(obj, op.path);
        if (!at) {
            problem(where, `patch path ${op.path} does not exist`);
            continue;
        }
        if (op.op === 'replace') {
            if (!(at.key in at.parent)) problem(where, `patch replaces ${op.path}, which is not there`);
            at.parent[at.key] = op.value;
        } else if (op.op === 'add') {
            if (Array.isArray(at.parent)) at.parent.splice(at.key === '-' ? at.parent.length : at.key, 0, op.value);
            else at.parent[at.key] = op.value;
        } else if (op.op === 'remove') {
            if (Array.isArray(at.parent)) at.parent.splice(at.key, 1);
            else delete at.parent[at.key];
        } else {
            problem(where, `patch op ${op.op} is not handled here`);
        }
    }
}

const CLUSTER_SCOPED = new Set(['Namespace']);

// kustomize build, for what these files use.
function build(dir) {
    const kfile = path.join(dir, 'kustomization.yaml');
    const k = readDocs(kfile)[0];
    let objects = [];
    for (const r of k.resources ?? []) {
        const p = path.join(dir, r);
        if (fs.statSync(p).isDirectory()) objects = objects.concat(build(p));
        else objects = objects.concat(readDocs(p).map((o) => ({ ...o, __file: path.relative(REPO, p) })));
    }
    if (k.namespace) {
        for (const o of objects) if (!CLUSTER_SCOPED.has(o.kind)) o.metadata = { ...o.metadata, namespace: k.namespace };
    }
    for (const p of k.patches ?? []) {
        const t = p.target ?? {};
        const hits = objects.filter((o) => o.kind === t.kind && (!t.name || o.metadata?.name === t.name)
            && (!t.group || o.apiVersion.startsWith(`${t.group}/`)));
        if (hits.length === 0) problem(path.relative(REPO, kfile), `patch target ${t.kind}/${t.name} matches nothing`);
        for (const o of hits) applyPatch(o, YAML.parse(p.patch), path.relative(REPO, kfile));
    }
    return objects;
}

async function schemaCheck(o, where) {
    const obj = { ...o };
    delete obj.__file;
    let mod;
    try {
        mod = await import(`kubernetes-models/${obj.apiVersion}`);
    } catch {
        problem(where, `no schema for apiVersion ${obj.apiVersion}`);
        return;
    }
    const Model = mod[obj.kind];
    if (!Model) {
        problem(where, `no kind ${obj.kind} in ${obj.apiVersion}`);
        return;
    }
    try {
        new Model(obj).validate();
    } catch (err) {
        problem(where, `${obj.kind}/${obj.metadata?.name}: ${err.message.split('\n').slice(0, 3).join(' ')}`);
    }
}

const daemonFlags = new Set([...fs.readFileSync(path.join(REPO, 'server/config.cpp'), 'utf8')
    .matchAll(/\{"([a-z0-9-]+)",/g)].map((m) => m[1]));
const daemonMetrics = new Set([...fs.readFileSync(path.join(REPO, 'server/metrics.cpp'), 'utf8')
    .matchAll(/\b(surlens_[a-z_]+)\b/g)].map((m) => m[1]));
const envName = (flag) => `SURLENS_${flag.toUpperCase().replace(/-/g, '_')}`;
const daemonEnv = new Set([...daemonFlags].map(envName).concat(['SURLENS_TOKEN']));

const selects = (selector, labels) => Object.entries(selector ?? {}).every(([k, v]) => labels?.[k] === v);

function references(objects, where) {
    const byKind = (k) => objects.filter((o) => o.kind === k);
    const pods = byKind('StatefulSet').concat(byKind('Deployment'));
    if (pods.length === 0) problem(where, 'no StatefulSet or Deployment');
    for (const w of pods) {
        const tpl = w.spec.template;
        if (!selects(w.spec.selector.matchLabels, tpl.metadata.labels)) problem(where, `${w.metadata.name}: selector misses its pods`);
        const vols = new Set((tpl.spec.volumes ?? []).map((v) => v.name)
            .concat((w.spec.volumeClaimTemplates ?? []).map((v) => v.metadata.name)));
        for (const c of tpl.spec.containers) {
            const ports = new Set((c.ports ?? []).map((p) => p.name));
            for (const m of c.volumeMounts ?? []) if (!vols.has(m.name)) problem(where, `${c.name}: mounts unknown volume ${m.name}`);
            for (const probe of ['startupProbe', 'readinessProbe', 'livenessProbe']) {
                const port = c[probe]?.httpGet?.port;
                if (port && typeof port === 'string' && !ports.has(port)) problem(where, `${c.name}: ${probe} on unknown port ${port}`);
                if (c[probe]?.httpGet && c[probe].httpGet.path !== '/healthz') problem(where, `${probe} is not on /healthz`);
            }
            for (const a of c.args ?? []) {
                if (a.startsWith('--') && !daemonFlags.has(a.slice(2))) problem(where, `${c.name}: the daemon has no flag ${a}`);
            }
            // Behind a proxy every session comes from the proxy's address: the per-address cap
            // (default 16) must not be lower than the pod's cap, or it caps all users together.
            const arg = (flag) => { const i = (c.args ?? []).indexOf(flag); return i >= 0 ? Number(c.args[i + 1]) : null; };
            const perPod = arg('--max-sessions');
            const perAddress = arg('--max-sessions-per-address') ?? 16;
            if (perPod !== null && perAddress < perPod) problem(where, `${c.name}: --max-sessions-per-address ${perAddress} is below --max-sessions ${perPod}, and every session comes from the Ingress's address`);
            for (const e of c.env ?? []) if (!daemonEnv.has(e.name)) problem(where, `${c.name}: the daemon reads no ${e.name}`);
            for (const ef of c.envFrom ?? []) {
                const cm = objects.find((o) => o.kind === 'ConfigMap' && o.metadata.name === ef.configMapRef?.name);
                if (ef.configMapRef && !cm) problem(where, `${c.name}: envFrom names no ConfigMap ${ef.configMapRef.name}`);
                for (const key of Object.keys(cm?.data ?? {})) if (!daemonEnv.has(key)) problem(where, `ConfigMap ${cm.metadata.name}: the daemon reads no ${key}`);
            }
            if (!c.securityContext?.readOnlyRootFilesystem) problem(where, `${c.name}: root file system not read-only`);
        }
        if (!tpl.spec.securityContext?.runAsNonRoot) problem(where, `${w.metadata.name}: may run as root`);
        if (!tpl.metadata.annotations?.['prometheus.io/scrape']) problem(where, `${w.metadata.name}: no Prometheus scrape annotation`);
    }
    const podLabels = pods.map((w) => w.spec.template.metadata.labels);
    for (const s of byKind('Service')) {
        if (!podLabels.some((l) => selects(s.spec.selector, l))) problem(where, `Service ${s.metadata.name} selects no pods`);
        const names = new Set(pods.flatMap((w) => w.spec.template.spec.containers.flatMap((c) => (c.ports ?? []).map((p) => p.name))));
        for (const p of s.spec.ports) if (typeof p.targetPort === 'string' && !names.has(p.targetPort)) problem(where, `Service ${s.metadata.name}: no container port ${p.targetPort}`);
    }
    // A browser opens the viewer at an Ingress host; the daemon accepts its WebSocket only when
    // that origin is allowed (its own listening address is not what the browser sees).
    const origins = new Set(pods.flatMap((w) => w.spec.template.spec.containers.flatMap((c) => (c.env ?? [])
        .filter((e) => e.name === 'SURLENS_ALLOW_ORIGIN').flatMap((e) => String(e.value).split(',')))));
    for (const i of byKind('Ingress')) {
        const scheme = (i.spec.tls ?? []).length ? 'https' : 'http';
        for (const r of i.spec.rules) {
            if (r.host && !origins.has(`${scheme}://${r.host}`) && !origins.has('*')) {
                problem(where, `Ingress ${i.metadata.name}: the daemon does not allow the origin ${scheme}://${r.host} (SURLENS_ALLOW_ORIGIN)`);
            }
            for (const p of r.http.paths) {
                const svc = byKind('Service').find((s) => s.metadata.name === p.backend.service.name);
                if (!svc) problem(where, `Ingress ${i.metadata.name}: no Service ${p.backend.service.name}`);
                else if (!svc.spec.ports.some((sp) => sp.name === p.backend.service.port.name || sp.port === p.backend.service.port.number)) problem(where, `Ingress ${i.metadata.name}: no such port on ${svc.metadata.name}`);
            }
        }
    }
    for (const h of byKind('HorizontalPodAutoscaler')) {
        const t = h.spec.scaleTargetRef;
        if (!objects.some((o) => o.kind === t.kind && o.metadata.name === t.name)) problem(where, `HPA ${h.metadata.name}: no ${t.kind} ${t.name}`);
        for (const m of h.spec.metrics ?? []) {
            if (m.type === 'Pods' && !daemonMetrics.has(m.pods.metric.name)) problem(where, `HPA ${h.metadata.name}: the daemon exports no ${m.pods.metric.name}`);
        }
    }
    for (const b of byKind('PodDisruptionBudget')) {
        if (!podLabels.some((l) => selects(b.spec.selector.matchLabels, l))) problem(where, `PDB ${b.metadata.name} selects no pods`);
    }
}

// The validator must be able to fail: a wrong type where the schema wants an integer.
{
    const { Service } = await import('kubernetes-models/v1');
    let refused = false;
    try {
        new Service({ metadata: { name: 'x' }, spec: { ports: [{ port: 'eighty' }] } }).validate();
    } catch {
        refused = true;
    }
    if (!refused) problem('self-test', 'a Service with port "eighty" passed the schema check');
}

const kustomizations = [BASE, ...fs.readdirSync(BASE, { withFileTypes: true })
    .filter((d) => d.isDirectory() && fs.existsSync(path.join(BASE, d.name, 'kustomization.yaml')))
    .map((d) => path.join(BASE, d.name))];
let count = 0;
for (const dir of kustomizations) {
    const where = path.relative(REPO, dir);
    const objects = build(dir);
    for (const o of objects) {
        await schemaCheck(o, `${where} (${o.__file})`);
        ++count;
    }
    references(objects, where);
}
for (const p of problems) console.error(`k8s: ${p}`);
if (problems.length) process.exit(1);
console.log(`k8s: ${kustomizations.length} kustomizations, ${count} objects valid`);
