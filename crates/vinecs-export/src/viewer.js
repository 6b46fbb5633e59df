// The report's 3D view: plays the run's exported glb (inlined as base64) with WebGL 1.
// It reads the glb itself (nodes, skin, animation, morph targets, COLOR_0 or a base
// colour texture) and skins on the CPU, so it evaluates exactly the file a user takes to
// an engine. "learned" applies the morph targets (the learned field's deformation),
// "static" leaves them out (the bone-heat rig alone).
// The canvas reports its state for tests: data-status ("drawn" after the first frame, or
// "error") and data-rect (its box in page pixels: x,y,width,height); errors go to
// #viewer-errors. The screenshot tests check the drawn pixels.
(function () {
  "use strict";
  const errors = document.getElementById("viewer-errors");
  const canvas = document.getElementById("viewer-canvas");
  function fail(msg) {
    canvas.dataset.status = "error";
    errors.textContent += msg + "\n";
  }
  window.addEventListener("error", (e) => fail(String(e.message)));
  const origError = console.error;
  console.error = function () {
    fail(Array.from(arguments).join(" "));
    origError.apply(console, arguments);
  };

  function decodeBase64(text) {
    const bin = atob(text);
    const out = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out;
  }

  function parseGlb(bytes) {
    const dv = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    if (dv.getUint32(0, true) !== 0x46546c67) throw new Error("not a glb");
    let off = 12, json = null, bin = null;
    while (off < bytes.byteLength) {
      const len = dv.getUint32(off, true), type = dv.getUint32(off + 4, true);
      const chunk = bytes.subarray(off + 8, off + 8 + len);
      if (type === 0x4e4f534a) json = JSON.parse(new TextDecoder().decode(chunk));
      else if (type === 0x004e4942) bin = chunk;
      off += 8 + len;
    }
    return { json, bin };
  }

  const COMPONENTS = { SCALAR: 1, VEC2: 2, VEC3: 3, VEC4: 4, MAT4: 16 };
  const ARRAYS = { 5126: Float32Array, 5125: Uint32Array, 5123: Uint16Array, 5121: Uint8Array };
  const NORMALIZE = { 5123: 65535, 5121: 255 };

  function accessor(gltf, index) {
    const a = gltf.json.accessors[index];
    const view = gltf.json.bufferViews[a.bufferView];
    const n = COMPONENTS[a.type], Type = ARRAYS[a.componentType];
    const start = gltf.bin.byteOffset + (view.byteOffset || 0) + (a.byteOffset || 0);
    const stride = view.byteStride || n * Type.BYTES_PER_ELEMENT;
    const out = new Float32Array(a.count * n);
    const dv = new DataView(gltf.bin.buffer);
    const scale = a.normalized ? NORMALIZE[a.componentType] : 1;
    for (let i = 0; i < a.count; i++) {
      for (let c = 0; c < n; c++) {
        const p = start + i * stride + c * Type.BYTES_PER_ELEMENT;
        let v;
        if (a.componentType === 5126) v = dv.getFloat32(p, true);
        else if (a.componentType === 5125) v = dv.getUint32(p, true);
        else if (a.componentType === 5123) v = dv.getUint16(p, true);
        else v = dv.getUint8(p);
        out[i * n + c] = v / scale;
      }
    }
    return { data: out, n, count: a.count };
  }

  // Column-major 4x4 matrices, as glTF stores them.
  function mul(a, b) {
    const o = new Float32Array(16);
    for (let c = 0; c < 4; c++)
      for (let r = 0; r < 4; r++) {
        let s = 0;
        for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
        o[c * 4 + r] = s;
      }
    return o;
  }
  function trs(t, q, s) {
    const [x, y, z, w] = q;
    const m = new Float32Array([
      (1 - 2 * (y * y + z * z)) * s[0], 2 * (x * y + z * w) * s[0], 2 * (x * z - y * w) * s[0], 0,
      2 * (x * y - z * w) * s[1], (1 - 2 * (x * x + z * z)) * s[1], 2 * (y * z + x * w) * s[1], 0,
      2 * (x * z + y * w) * s[2], 2 * (y * z - x * w) * s[2], (1 - 2 * (x * x + y * y)) * s[2], 0,
      t[0], t[1], t[2], 1,
    ]);
    return m;
  }

  function sample(sampler, time) {
    const times = sampler.input.data, out = sampler.output, n = sampler.width;
    const get = (i) => Array.from(out.data.subarray(i * n, i * n + n));
    if (time <= times[0]) return get(0);
    const last = times.length - 1;
    if (time >= times[last]) return get(last);
    let i = 0;
    while (times[i + 1] < time) i++;
    if (sampler.interpolation === "STEP") return get(i);
    const u = (time - times[i]) / (times[i + 1] - times[i]);
    const a = get(i), b = get(i + 1);
    if (sampler.path === "rotation") {
      let dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
      const sign = dot < 0 ? -1 : 1;
      const q = a.map((v, k) => v * (1 - u) + sign * b[k] * u);
      const len = Math.hypot(q[0], q[1], q[2], q[3]);
      return q.map((v) => v / len);
    }
    return a.map((v, k) => v * (1 - u) + b[k] * u);
  }

  function setup(gltf) {
    const j = gltf.json;
    const meshNode = j.nodes.findIndex((n) => n.mesh !== undefined);
    const prim = j.meshes[j.nodes[meshNode].mesh].primitives[0];
    const at = prim.attributes;
    const model = {
      gltf,
      rest: accessor(gltf, at.POSITION).data,
      indices: accessor(gltf, prim.indices).data,
      color: at.COLOR_0 !== undefined ? accessor(gltf, at.COLOR_0) : null,
      uv: at.TEXCOORD_0 !== undefined ? accessor(gltf, at.TEXCOORD_0).data : null,
      influences: [],
      targets: (prim.targets || []).map((t) => accessor(gltf, t.POSITION).data),
      skin: j.nodes[meshNode].skin !== undefined ? j.skins[j.nodes[meshNode].skin] : null,
      meshNode,
      parents: new Int32Array(j.nodes.length).fill(-1),
      samplers: [],
      duration: 0,
      material: j.materials && prim.material !== undefined ? j.materials[prim.material] : null,
    };
    for (let k = 0; at["JOINTS_" + k] !== undefined; k++)
      model.influences.push([accessor(gltf, at["JOINTS_" + k]).data, accessor(gltf, at["WEIGHTS_" + k]).data]);
    j.nodes.forEach((n, i) => (n.children || []).forEach((c) => (model.parents[c] = i)));
    if (model.skin) model.ibm = accessor(gltf, model.skin.inverseBindMatrices).data;
    const anim = (j.animations || [])[0];
    if (anim)
      for (const ch of anim.channels) {
        const s = anim.samplers[ch.sampler];
        const input = accessor(gltf, s.input), output = accessor(gltf, s.output);
        model.samplers.push({
          node: ch.target.node, path: ch.target.path, interpolation: s.interpolation || "LINEAR",
          // A weights channel holds one value per morph target per keyframe.
          input, output, width: (output.count / input.count) * output.n,
        });
        model.duration = Math.max(model.duration, input.data[input.count - 1]);
      }
    model.frameTime = anim ? model.duration / Math.max(1, model.samplers[0].input.count - 1) : 0;
    return model;
  }

  // Skinned (and, when `learned`, morphed) positions at `time`.
  function pose(model, time, learned) {
    const nodes = model.gltf.json.nodes;
    const local = nodes.map((n) => ({
      t: (n.translation || [0, 0, 0]).slice(), r: (n.rotation || [0, 0, 0, 1]).slice(), s: (n.scale || [1, 1, 1]).slice(),
    }));
    let weights = (model.gltf.json.meshes[nodes[model.meshNode].mesh].weights || []).slice();
    for (const s of model.samplers) {
      const v = sample(s, time);
      if (s.path === "translation") local[s.node].t = v;
      else if (s.path === "rotation") local[s.node].r = v;
      else if (s.path === "scale") local[s.node].s = v;
      else if (s.path === "weights") weights = v;
    }
    const world = new Array(nodes.length);
    const visit = (i) => {
      if (world[i]) return world[i];
      const m = trs(local[i].t, local[i].r, local[i].s);
      world[i] = model.parents[i] >= 0 ? mul(visit(model.parents[i]), m) : m;
      return world[i];
    };
    const nv = model.rest.length / 3;
    const base = Float32Array.from(model.rest);
    if (learned)
      model.targets.forEach((d, k) => {
        const w = weights[k] || 0;
        if (w !== 0) for (let i = 0; i < base.length; i++) base[i] += w * d[i];
      });
    if (!model.skin) return base;
    const joints = model.skin.joints.map((node, k) => mul(visit(node), model.ibm.subarray(k * 16, k * 16 + 16)));
    const out = new Float32Array(base.length);
    for (let v = 0; v < nv; v++) {
      const x = base[v * 3], y = base[v * 3 + 1], z = base[v * 3 + 2];
      let ox = 0, oy = 0, oz = 0;
      for (const [js, ws] of model.influences)
        for (let c = 0; c < 4; c++) {
          const w = ws[v * 4 + c];
          if (w === 0) continue;
          const m = joints[js[v * 4 + c]];
          ox += w * (m[0] * x + m[4] * y + m[8] * z + m[12]);
          oy += w * (m[1] * x + m[5] * y + m[9] * z + m[13]);
          oz += w * (m[2] * x + m[6] * y + m[10] * z + m[14]);
        }
      out[v * 3] = ox; out[v * 3 + 1] = oy; out[v * 3 + 2] = oz;
    }
    return out;
  }

  function normals(pos, idx) {
    const n = new Float32Array(pos.length);
    for (let t = 0; t < idx.length; t += 3) {
      const a = idx[t] * 3, b = idx[t + 1] * 3, c = idx[t + 2] * 3;
      const ux = pos[b] - pos[a], uy = pos[b + 1] - pos[a + 1], uz = pos[b + 2] - pos[a + 2];
      const vx = pos[c] - pos[a], vy = pos[c + 1] - pos[a + 1], vz = pos[c + 2] - pos[a + 2];
      const nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
      for (const i of [a, b, c]) { n[i] += nx; n[i + 1] += ny; n[i + 2] += nz; }
    }
    return n;
  }

  const VS = "attribute vec3 p; attribute vec3 n; attribute vec3 col; attribute vec2 uv;" +
    "uniform mat4 mvp; uniform mat4 view; varying vec3 vn; varying vec3 vc; varying vec2 vuv;" +
    "void main(){ gl_Position = mvp * vec4(p, 1.0); vn = mat3(view) * n; vc = col; vuv = uv; }";
  const FS = "precision mediump float; varying vec3 vn; varying vec3 vc; varying vec2 vuv;" +
    "uniform sampler2D tex; uniform float useTex;" +
    "void main(){ vec3 n = normalize(vn); float l = 0.25 + 0.75 * abs(n.z);" +
    " vec3 base = mix(vc, texture2D(tex, vuv).rgb, useTex); gl_FragColor = vec4(base * l, 1.0); }";

  function perspective(fovy, aspect, near, far) {
    const f = 1 / Math.tan(fovy / 2);
    return new Float32Array([f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) / (near - far), -1, 0, 0, (2 * far * near) / (near - far), 0]);
  }
  function lookAt(eye, target) {
    const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    const norm = (a) => { const l = Math.hypot(a[0], a[1], a[2]); return a.map((v) => v / l); };
    const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    const z = norm(sub(eye, target)), x = norm(cross([0, 1, 0], z)), y = cross(z, x);
    const d = (a) => -(a[0] * eye[0] + a[1] * eye[1] + a[2] * eye[2]);
    return new Float32Array([x[0], y[0], z[0], 0, x[1], y[1], z[1], 0, x[2], y[2], z[2], 0, d(x), d(y), d(z), 1]);
  }

  function start(model) {
    const gl = canvas.getContext("webgl", { antialias: true });
    if (!gl) throw new Error("WebGL is not available in this browser");
    if (model.indices.length && model.rest.length / 3 > 65535 && !gl.getExtension("OES_element_index_uint"))
      throw new Error("this browser cannot draw meshes over 65,535 vertices");
    const compile = (type, src) => {
      const s = gl.createShader(type);
      gl.shaderSource(s, src); gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
      return s;
    };
    const prog = gl.createProgram();
    gl.attachShader(prog, compile(gl.VERTEX_SHADER, VS));
    gl.attachShader(prog, compile(gl.FRAGMENT_SHADER, FS));
    gl.linkProgram(prog);
    if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(prog));
    gl.useProgram(prog);
    const nv = model.rest.length / 3;
    const buffer = (data, name, size) => {
      const b = gl.createBuffer();
      gl.bindBuffer(gl.ARRAY_BUFFER, b);
      gl.bufferData(gl.ARRAY_BUFFER, data, gl.DYNAMIC_DRAW);
      const loc = gl.getAttribLocation(prog, name);
      gl.enableVertexAttribArray(loc);
      gl.vertexAttribPointer(loc, size, gl.FLOAT, false, 0, 0);
      return b;
    };
    const posBuf = buffer(model.rest, "p", 3);
    const nrmBuf = buffer(normals(model.rest, model.indices), "n", 3);
    const colors = new Float32Array(nv * 3).fill(0.78);
    if (model.color)
      for (let v = 0; v < nv; v++)
        for (let c = 0; c < 3; c++) colors[v * 3 + c] = model.color.data[v * model.color.n + c];
    buffer(colors, "col", 3);
    buffer(model.uv || new Float32Array(nv * 2), "uv", 2);
    const idx = gl.createBuffer();
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, idx);
    const big = nv > 65535;
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, big ? Uint32Array.from(model.indices) : Uint16Array.from(model.indices), gl.STATIC_DRAW);
    gl.uniform1f(gl.getUniformLocation(prog, "useTex"), 0);
    const texInfo = model.material && model.material.pbrMetallicRoughness && model.material.pbrMetallicRoughness.baseColorTexture;
    if (texInfo && model.uv) {
      const j = model.gltf.json;
      const image = j.images[j.textures[texInfo.index].source];
      const view = j.bufferViews[image.bufferView];
      const bytes = model.gltf.bin.subarray(view.byteOffset || 0, (view.byteOffset || 0) + view.byteLength);
      const img = new Image();
      img.onload = () => {
        const t = gl.createTexture();
        gl.bindTexture(gl.TEXTURE_2D, t);
        gl.pixelStorei(gl.UNPACK_FLIP_Y_WEBGL, false);
        gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGB, gl.RGB, gl.UNSIGNED_BYTE, img);
        gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.LINEAR);
        gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
        gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
        gl.uniform1f(gl.getUniformLocation(prog, "useTex"), 1);
        dirty = true;
      };
      img.src = URL.createObjectURL(new Blob([bytes], { type: image.mimeType || "image/png" }));
    }
    // Frame the rest mesh.
    const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    const first = pose(model, 0, true);
    for (let i = 0; i < first.length; i++) { lo[i % 3] = Math.min(lo[i % 3], first[i]); hi[i % 3] = Math.max(hi[i % 3], first[i]); }
    const center = [0, 1, 2].map((k) => (lo[k] + hi[k]) / 2);
    const radius = Math.max(1e-3, Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) / 2);
    let yaw = 0, pitch = 0.1, dist = radius * 3;
    const play = document.getElementById("viewer-play");
    const slider = document.getElementById("viewer-frame");
    const label = document.getElementById("viewer-label");
    const learnedBox = document.getElementById("viewer-learned");
    const frames = model.frameTime > 0 ? Math.round(model.duration / model.frameTime) + 1 : 1;
    slider.max = String(frames - 1);
    learnedBox.disabled = model.targets.length === 0;
    if (model.targets.length === 0) learnedBox.checked = false;
    let playing = true, frame = 0, last = null, dirty = true;
    // `report.html#frame=5&mode=static` opens paused at frame 5 with the static rig.
    const hash = new URLSearchParams(location.hash.slice(1));
    if (hash.has("frame")) {
      frame = Math.max(0, Math.min(frames - 1, Number(hash.get("frame")) || 0));
      playing = false;
      play.textContent = "Play";
    }
    if (hash.get("mode") === "static") learnedBox.checked = false;
    play.onclick = () => { playing = !playing; play.textContent = playing ? "Pause" : "Play"; };
    slider.oninput = () => { frame = Number(slider.value); playing = false; play.textContent = "Play"; dirty = true; };
    learnedBox.onchange = () => (dirty = true);
    let drag = null;
    canvas.onpointerdown = (e) => { drag = [e.clientX, e.clientY]; canvas.setPointerCapture(e.pointerId); };
    canvas.onpointerup = () => (drag = null);
    canvas.onpointermove = (e) => {
      if (!drag) return;
      yaw -= (e.clientX - drag[0]) * 0.01;
      pitch = Math.max(-1.4, Math.min(1.4, pitch + (e.clientY - drag[1]) * 0.01));
      drag = [e.clientX, e.clientY]; dirty = true;
    };
    canvas.onwheel = (e) => { e.preventDefault(); dist *= Math.exp(e.deltaY * 0.001); dirty = true; };
    gl.enable(gl.DEPTH_TEST);
    function draw() {
      const learned = learnedBox.checked;
      const pos = pose(model, frame * model.frameTime, learned);
      gl.bindBuffer(gl.ARRAY_BUFFER, posBuf); gl.bufferData(gl.ARRAY_BUFFER, pos, gl.DYNAMIC_DRAW);
      gl.bindBuffer(gl.ARRAY_BUFFER, nrmBuf); gl.bufferData(gl.ARRAY_BUFFER, normals(pos, model.indices), gl.DYNAMIC_DRAW);
      const eye = [center[0] + dist * Math.cos(pitch) * Math.sin(yaw), center[1] + dist * Math.sin(pitch), center[2] + dist * Math.cos(pitch) * Math.cos(yaw)];
      const view = lookAt(eye, center);
      const mvp = mul(perspective(0.7, canvas.width / canvas.height, radius * 0.05, radius * 20), view);
      gl.uniformMatrix4fv(gl.getUniformLocation(prog, "mvp"), false, mvp);
      gl.uniformMatrix4fv(gl.getUniformLocation(prog, "view"), false, view);
      gl.viewport(0, 0, canvas.width, canvas.height);
      gl.clearColor(0.96, 0.96, 0.96, 1);
      gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
      gl.drawElements(gl.TRIANGLES, model.indices.length, big ? gl.UNSIGNED_INT : gl.UNSIGNED_SHORT, 0);
      slider.value = String(frame);
      label.textContent = `frame ${frame + 1} / ${frames} · ${learned ? "learned (morph targets on)" : "static rig (morph targets off)"}`;
      if (hash.has("probe")) {
        // `#…&probe`: the posed positions of the first vertices, for tests to compare
        // with `vinecs pose --run`.
        const k = Math.min(pos.length, 3 * Number(hash.get("probe") || 32));
        canvas.dataset.probe = Array.from(pos.subarray(0, k), (v) => v.toFixed(6)).join(",");
      }
      if (canvas.dataset.status !== "error" && canvas.dataset.status !== "drawn") {
        const r = canvas.getBoundingClientRect();
        canvas.dataset.rect = [r.left + scrollX, r.top + scrollY, r.width, r.height].map(Math.round).join(",");
        canvas.dataset.status = "drawn";
      }
    }
    function tick(now) {
      if (playing && model.frameTime > 0) {
        if (last === null) last = now;
        const steps = Math.floor((now - last) / 1000 / model.frameTime);
        if (steps > 0) { frame = (frame + steps) % frames; last += steps * model.frameTime * 1000; dirty = true; }
      } else last = null;
      if (dirty) { dirty = false; draw(); }
      requestAnimationFrame(tick);
    }
    draw();
    requestAnimationFrame(tick);
  }

  try {
    const glb = parseGlb(decodeBase64(document.getElementById("viewer-glb").textContent.trim()));
    start(setup(glb));
  } catch (e) {
    fail("3D view: " + (e && e.message ? e.message : e));
  }
})();
