// nerfcl view: orbit / pan / zoom camera, progressive frame requests (newest wins) and live model polling.
// Conventions follow nerfcl's data/conventions.h: camera-to-world rows, OpenGL camera (x right, y up,
// looking down -z), pinhole intrinsics in pixels of the requested frame.
"use strict";

(() => {
  const canvas = document.getElementById("frame");
  const context2d = canvas.getContext("2d");
  const stage = document.getElementById("stage");
  const statusLine = document.getElementById("status");
  const messageLine = document.getElementById("message");
  const presetSelect = document.getElementById("preset");
  const resolutionInput = document.getElementById("resolution");
  const resolutionValue = document.getElementById("resolution-value");

  const kIdleMs = 250;         // no input for this long: the camera has stopped, refine the frame
  const kCoarseDivisor = 4;    // moving frames have 1/4 of the long side (1/16 of the pixels)
  const kMinSide = 32;
  const kInfoPollMs = 2000;    // live training: how often the model's step is checked
  const kMinElevation = -89 * Math.PI / 180, kMaxElevation = 89 * Math.PI / 180;

  // ---- small vector helpers (double precision) ----
  const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const scale = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const normalize = (a) => { const n = Math.hypot(a[0], a[1], a[2]); return n > 0 ? scale(a, 1 / n) : [0, 0, 1]; };

  // The client's identity and request counter: the server drops a request of ours once a newer one came.
  const clientId = "c" + Math.random().toString(36).slice(2, 12);
  let sequence = 0;

  const state = {
    info: null,
    // Orbit camera: position = target + radius (cos el (cos az e1 + sin az e2) + sin el up).
    target: [0, 0, 0], up: [0, 0, 1], radius: 4, azimuth: 0, elevation: 0.5,
    baseIntrinsics: { width: 400, height: 400, fx: 0.5 * 400 / Math.tan(20 * Math.PI / 180), fy: 0, cx: 200, cy: 200 },
    presetPose: null,        // a training view's exact pose, shown until the user moves the camera
    presetIntrinsics: null,
    mode: "color",
    interacting: false, idleTimer: null,
    inFlight: false, wantedKey: null, shownKey: null,
    step: -1, frameTimes: [], lastRenderMs: 0, lastFrame: null, frames: 0,
  };
  // Read by the headless-browser test (tests/view/test_view_browser.cpp).
  window.nerfclViewer = state;

  // e1, e2: an orthonormal basis of the plane normal to up (e1 from the world axis least aligned with up).
  function orbitBasis(up) {
    const axes = [[1, 0, 0], [0, 1, 0], [0, 0, 1]];
    let axis = axes[0];
    for (const a of axes) if (Math.abs(dot(a, up)) < Math.abs(dot(axis, up))) axis = a;
    const e1 = normalize(sub(axis, scale(up, dot(axis, up))));
    return [e1, cross(up, e1)];
  }

  function orbitPosition() {
    const [e1, e2] = orbitBasis(state.up);
    const ce = Math.cos(state.elevation);
    const offset = add(add(scale(e1, ce * Math.cos(state.azimuth)), scale(e2, ce * Math.sin(state.azimuth))),
                       scale(state.up, Math.sin(state.elevation)));
    return add(state.target, scale(offset, state.radius));
  }

  // Camera-to-world rows of a camera at position looking at target with up as the image's up direction.
  function lookAt(position, target, up) {
    const forward = normalize(sub(target, position));
    const right = normalize(cross(forward, up));
    const cameraUp = cross(right, forward);
    return [right[0], cameraUp[0], -forward[0], position[0],
            right[1], cameraUp[1], -forward[1], position[1],
            right[2], cameraUp[2], -forward[2], position[2],
            0, 0, 0, 1];
  }

  function currentPose() {
    return state.presetPose ? state.presetPose.slice() : lookAt(orbitPosition(), state.target, state.up);
  }

  // Orbit parameters that put the camera at a pose's position looking along its axis (roll dropped):
  // the new target lies on the optical axis at the depth of the scene's orbit target.
  function adoptPose(pose) {
    const position = [pose[3], pose[7], pose[11]];
    const forward = normalize([-pose[2], -pose[6], -pose[10]]);
    const sceneTarget = state.info ? state.info.cameras.orbit.target : [0, 0, 0];
    let depth = dot(sub(sceneTarget, position), forward);
    if (!(depth > 1e-3 * state.radius)) depth = state.radius;
    state.target = add(position, scale(forward, depth));
    state.radius = depth;
    const [e1, e2] = orbitBasis(state.up);
    const offset = normalize(sub(position, state.target));
    state.elevation = Math.min(kMaxElevation, Math.max(kMinElevation, Math.asin(Math.max(-1, Math.min(1, dot(offset, state.up))))));
    state.azimuth = Math.atan2(dot(offset, e2), dot(offset, e1));
  }

  // The frame size for a long side of `side` pixels, intrinsics scaled from base (cx, cy, f with the size).
  function frameIntrinsics(base, side) {
    const s = side / Math.max(base.width, base.height);
    const width = Math.max(1, Math.round(base.width * s)), height = Math.max(1, Math.round(base.height * s));
    const sx = width / base.width, sy = height / base.height;
    return { width, height, fx: base.fx * sx, fy: (base.fy || base.fx) * sy, cx: base.cx * sx, cy: base.cy * sy };
  }

  const number = (x) => Number(x).toPrecision(9);

  function wantedRequest() {
    const fullSide = Number(resolutionInput.value);
    const side = state.interacting ? Math.max(kMinSide, Math.round(fullSide / kCoarseDivisor)) : fullSide;
    const k = frameIntrinsics(state.presetIntrinsics || state.baseIntrinsics, side);
    const params = {
      pose: currentPose().slice(0, 12).map(number).join(","),
      width: k.width, height: k.height, fx: number(k.fx), fy: number(k.fy), cx: number(k.cx), cy: number(k.cy),
      mode: state.mode, format: state.interacting ? "jpg" : "png",
    };
    // The key names the picture: these parameters rendered from the model at this step.
    const base = JSON.stringify(params);
    return { params, base, key: base + "@" + state.step, coarse: state.interacting };
  }

  // Sends the newest wanted frame when none is in flight; a response triggers the next one, so the
  // server never holds more than one request of ours and a moving camera skips the poses in between.
  function pump() {
    if (state.inFlight || !state.info || !state.info.model.ready) return;
    const wanted = wantedRequest();
    if (wanted.key === state.shownKey) return;
    state.inFlight = true;
    state.wantedKey = wanted.key;
    const query = new URLSearchParams({ ...wanted.params, client: clientId, seq: String(++sequence) });
    fetch("api/frame?" + query.toString())
      .then(async (response) => {
        if (response.status === 200) {
          const blob = await response.blob();
          const bitmap = await createImageBitmap(blob);
          if (canvas.width !== bitmap.width || canvas.height !== bitmap.height) {
            canvas.width = bitmap.width;
            canvas.height = bitmap.height;
          }
          context2d.drawImage(bitmap, 0, 0);
          bitmap.close();
          canvas.classList.toggle("coarse", wanted.coarse);
          fitCanvas();
          const step = Number(response.headers.get("X-Nerfcl-Step") || -1);
          state.step = step;
          state.shownKey = wanted.base + "@" + step;
          state.lastRenderMs = Number(response.headers.get("X-Nerfcl-Render-Ms") || 0);
          state.frames += 1;
          state.lastFrame = { width: canvas.width, height: canvas.height, coarse: wanted.coarse, key: wanted.key };
          const now = performance.now();
          state.frameTimes.push(now);
          while (state.frameTimes.length && now - state.frameTimes[0] > 1000) state.frameTimes.shift();
          messageLine.textContent = "";
        } else if (response.status !== 409) {  // 409: superseded by our own newer request
          messageLine.textContent = "frame refused (HTTP " + response.status + "): " + (await response.text());
          if (response.status === 503) await new Promise((r) => setTimeout(r, 500));
          else state.shownKey = wanted.key;  // a 4xx would repeat: wait for the camera to change
        }
      })
      .catch(async (error) => {  // the server is gone or the frame did not decode: retry in a second
        messageLine.textContent = "no answer from the server: " + error;
        await new Promise((r) => setTimeout(r, 1000));
      })
      .finally(() => { state.inFlight = false; updateStatus(); pump(); });
  }

  function updateStatus() {
    const info = state.info;
    const fps = state.frameTimes.length;
    const lines = [];
    if (info) {
      lines.push(info.model.type + " · step " + info.model.step);
      if (!/^step \d+$/.test(info.model.status)) lines.push(info.model.status);
      lines.push("device: " + info.device);
    }
    if (state.lastFrame) {
      lines.push(state.lastFrame.width + "×" + state.lastFrame.height + (state.lastFrame.coarse ? " (moving)" : ""));
      lines.push(fps + " frames/s · " + state.lastRenderMs.toFixed(0) + " ms render");
    }
    statusLine.textContent = lines.join("\n");
  }

  // The canvas keeps the frame's aspect and fills the stage.
  function fitCanvas() {
    const w = stage.clientWidth, h = stage.clientHeight;
    const s = Math.min(w / canvas.width, h / canvas.height);
    canvas.style.width = Math.floor(canvas.width * s) + "px";
    canvas.style.height = Math.floor(canvas.height * s) + "px";
  }

  // ---- input: pointer events cover mouse, pen and touch ----
  const pointers = new Map();  // pointerId -> {x, y}
  let pinchDistance = 0;

  function startInteraction() {
    if (state.presetPose) {  // leave the preset for the orbit that continues from it
      adoptPose(state.presetPose);
      state.presetPose = null;
      state.presetIntrinsics = null;
      presetSelect.value = "";
    }
    state.interacting = true;
    clearTimeout(state.idleTimer);
    state.idleTimer = setTimeout(() => { state.interacting = false; pump(); }, kIdleMs);
  }

  function orbitBy(dx, dy) {
    const radiansPerPixel = Math.PI / Math.max(300, stage.clientHeight);
    state.azimuth -= dx * radiansPerPixel;
    state.elevation = Math.min(kMaxElevation, Math.max(kMinElevation, state.elevation + dy * radiansPerPixel));
  }

  // Moves the target in the image plane by (dx, dy) pixels of the stage (the scene follows the pointer).
  function panBy(dx, dy) {
    const pose = lookAt(orbitPosition(), state.target, state.up);
    const right = [pose[0], pose[4], pose[8]], cameraUp = [pose[1], pose[5], pose[9]];
    const unitsPerPixel = state.radius / Math.max(300, stage.clientHeight);
    state.target = add(state.target, add(scale(right, -dx * unitsPerPixel), scale(cameraUp, dy * unitsPerPixel)));
  }

  function zoomBy(factor) {
    state.radius = Math.min(1e5, Math.max(1e-3, state.radius * factor));
  }

  stage.addEventListener("contextmenu", (event) => event.preventDefault());
  stage.addEventListener("pointerdown", (event) => {
    stage.setPointerCapture(event.pointerId);
    pointers.set(event.pointerId, { x: event.clientX, y: event.clientY, button: event.button, shift: event.shiftKey });
    stage.classList.add("dragging");
    if (pointers.size === 2) {
      const [a, b] = [...pointers.values()];
      pinchDistance = Math.hypot(a.x - b.x, a.y - b.y);
    }
  });
  stage.addEventListener("pointermove", (event) => {
    const previous = pointers.get(event.pointerId);
    if (!previous) return;
    const dx = event.clientX - previous.x, dy = event.clientY - previous.y;
    if (dx === 0 && dy === 0) return;
    startInteraction();
    if (pointers.size === 1) {
      if (previous.button === 2 || previous.shift || event.shiftKey) panBy(dx, dy);
      else orbitBy(dx, dy);
    } else if (pointers.size === 2) {  // two fingers: the midpoint pans, the spread zooms
      panBy(dx / 2, dy / 2);
      previous.x = event.clientX;
      previous.y = event.clientY;
      const [a, b] = [...pointers.values()];
      const distance = Math.hypot(a.x - b.x, a.y - b.y);
      if (pinchDistance > 0 && distance > 0) zoomBy(pinchDistance / distance);
      pinchDistance = distance;
    }
    previous.x = event.clientX;
    previous.y = event.clientY;
    pump();
  });
  const endPointer = (event) => {
    pointers.delete(event.pointerId);
    if (pointers.size === 0) stage.classList.remove("dragging");
    pinchDistance = 0;
  };
  stage.addEventListener("pointerup", endPointer);
  stage.addEventListener("pointercancel", endPointer);
  stage.addEventListener("wheel", (event) => {
    event.preventDefault();
    startInteraction();
    zoomBy(Math.exp(event.deltaY * 0.001));
    pump();
  }, { passive: false });

  // ---- controls ----
  for (const radio of document.querySelectorAll("input[name=mode]")) {
    radio.addEventListener("change", () => { state.mode = radio.value; pump(); });
  }
  resolutionInput.addEventListener("input", () => { resolutionValue.textContent = resolutionInput.value; pump(); });
  presetSelect.addEventListener("change", () => {
    const views = state.info.cameras.views;
    const index = presetSelect.value === "" ? -1 : Number(presetSelect.value);
    if (index >= 0 && index < views.length) {
      state.presetPose = views[index].camera_to_world.slice();
      state.presetIntrinsics = views[index];
    } else {
      state.presetPose = null;
      state.presetIntrinsics = null;
    }
    pump();
  });
  document.getElementById("reset").addEventListener("click", () => { resetCamera(); pump(); });
  window.addEventListener("resize", fitCanvas);

  // The orbit of the model's cameras, starting where the first test view (else the first view) stands.
  function resetCamera() {
    const cameras = state.info.cameras;
    state.target = cameras.orbit.target.slice();
    state.up = normalize(cameras.orbit.up);
    state.radius = cameras.orbit.radius;
    state.presetPose = null;
    state.presetIntrinsics = null;
    presetSelect.value = "";
    const views = cameras.views;
    const first = views.find((v) => v.name.startsWith("test/")) || views[0];
    if (first) {
      adoptPose(first.camera_to_world);
      state.baseIntrinsics = first;
    } else {
      state.azimuth = 0;
      state.elevation = 0.5;
    }
  }

  function applyInfo(info) {
    const first = !state.info || (!state.info.cameras && info.cameras);
    state.info = info;
    if (first && info.cameras) {
      presetSelect.length = 1;
      info.cameras.views.forEach((view, index) => presetSelect.add(new Option(view.name, String(index))));
      resetCamera();
      const base = state.baseIntrinsics;
      resolutionInput.value = String(Math.min(1024, Math.max(kMinSide, Math.max(base.width, base.height))));
      resolutionValue.textContent = resolutionInput.value;
    }
    if (info.model.step !== state.step && info.model.ready) state.step = info.model.step;  // a new checkpoint
    updateStatus();
    pump();
  }

  function pollInfo() {
    fetch("api/info")
      .then((response) => response.json())
      .then(applyInfo)
      .catch((error) => { messageLine.textContent = "no answer from the server: " + error; })
      .finally(() => setTimeout(pollInfo, kInfoPollMs));
  }

  resolutionValue.textContent = resolutionInput.value;
  pollInfo();
})();
