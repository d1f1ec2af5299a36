// The wire protocol of `polylight view` (docs/viewer.md § Protocol), as the
// page speaks it: JSON text messages to the server, JSON text and binary
// (little-endian) messages from it. Pure functions, no DOM and no socket.
//
// Every binary message starts with a 16-byte header: a 4-byte ASCII magic
// and three u32 words (crates/polylight-view/src/protocol.rs):
//   PLVM  mesh   version, vertex count n, triangle count t
//   PLVF  frame  frame number, vertex count n, format (1 = linear RGB f32)
//   PLVR  image  kind (1 reference, 2 heatmap, 3 vertex cube map), spp or vertex index, PNG byte length

/** Version of the binary layouts this page reads (`BINARY_VERSION` of the
 *  server, also sent as `hello.protocol` and in the mesh header). */
export const BINARY_VERSION = 1;

/** Frame payload format: linear RGB f32 per vertex (`FRAME_FORMAT_F32_RGB`). */
export const FRAME_FORMAT_F32_RGB = 1;

/** Bytes of every binary header: magic + three u32. */
export const HEADER_BYTES = 16;

/** Magics of the binary messages. */
export const MAGIC = Object.freeze({ mesh: 'PLVM', frame: 'PLVF', image: 'PLVR' });

/** Kinds of `PLVR` images, by the header's first word. */
export const IMAGE_KINDS = Object.freeze({ 1: 'reference', 2: 'heatmap', 3: 'vertex' });

/** A message the page cannot read. `fatal` is set when retrying cannot help
 *  (the server speaks another protocol version: reload the page). */
export class ProtocolError extends Error {
  /**
   * @param {string} message what is wrong, for the page's error list
   * @param {{fatal?: boolean}} [options]
   */
  constructor(message, { fatal = false } = {}) {
    super(message);
    this.name = 'ProtocolError';
    this.fatal = fatal;
  }
}

const LITTLE_ENDIAN = new Uint8Array(new Uint32Array([1]).buffer)[0] === 1;

function versionError(what, version) {
  return new ProtocolError(
    `${what} is of binary protocol version ${version}, this page reads version ${BINARY_VERSION}: ` +
      'the page and the server come from different builds of polylight (rebuild web/ and reload the page)',
    { fatal: true },
  );
}

/**
 * Decodes the 16-byte header of a binary message.
 * @param {ArrayBuffer} buf the whole message
 * @returns {{magic: string, words: [number, number, number]}}
 * @throws {ProtocolError} when the message is shorter than a header
 */
export function decodeHeader(buf) {
  if (!(buf instanceof ArrayBuffer) || buf.byteLength < HEADER_BYTES) {
    throw new ProtocolError(`binary message of ${buf?.byteLength ?? 0} bytes is shorter than its ${HEADER_BYTES}-byte header`);
  }
  const d = new DataView(buf, 0, HEADER_BYTES);
  const magic = String.fromCharCode(d.getUint8(0), d.getUint8(1), d.getUint8(2), d.getUint8(3));
  return { magic, words: [d.getUint32(4, true), d.getUint32(8, true), d.getUint32(12, true)] };
}

function expectLength(what, buf, bytes) {
  if (buf.byteLength !== bytes) {
    throw new ProtocolError(`${what}: ${buf.byteLength} bytes, its header announces ${bytes}`);
  }
}

/** Little-endian f32 (or u32) values at `offset`: a view when the platform is little-endian, else a copy. */
function view(Type, buf, offset, count) {
  if (LITTLE_ENDIAN) return new Type(buf, offset, count);
  const d = new DataView(buf, offset, 4 * count);
  const out = new Type(count);
  const get = Type === Float32Array ? (k) => d.getFloat32(4 * k, true) : (k) => d.getUint32(4 * k, true);
  for (let k = 0; k < count; k++) out[k] = get(k);
  return out;
}

/**
 * Decodes a mesh message (`PLVM`), checking its version word.
 * @param {ArrayBuffer} buf
 * @returns {{n: number, t: number, positions: Float32Array, normals: Float32Array, indices: Uint32Array, materials: Uint32Array}}
 * @throws {ProtocolError} a wrong magic, an unsupported version (fatal) or a wrong length
 */
export function decodeMesh(buf) {
  const { magic, words: [version, n, t] } = decodeHeader(buf);
  if (magic !== MAGIC.mesh) throw new ProtocolError(`expected a mesh message (${MAGIC.mesh}), got ${JSON.stringify(magic)}`);
  if (version !== BINARY_VERSION) throw versionError('the mesh message', version);
  expectLength(`mesh of ${n} vertices and ${t} triangles`, buf, HEADER_BYTES + 28 * n + 12 * t);
  let off = HEADER_BYTES;
  const positions = view(Float32Array, buf, off, 3 * n); off += 12 * n;
  const normals = view(Float32Array, buf, off, 3 * n); off += 12 * n;
  const indices = view(Uint32Array, buf, off, 3 * t); off += 12 * t;
  const materials = view(Uint32Array, buf, off, n);
  return { n, t, positions, normals, indices, materials };
}

/**
 * Decodes a frame message (`PLVF`), checking its format word.
 * @param {ArrayBuffer} buf
 * @returns {{frame: number, n: number, radiance: Float32Array}} linear RGB per vertex
 * @throws {ProtocolError} a wrong magic, an unsupported format (fatal) or a wrong length
 */
export function decodeFrame(buf) {
  const { magic, words: [frame, n, format] } = decodeHeader(buf);
  if (magic !== MAGIC.frame) throw new ProtocolError(`expected a frame message (${MAGIC.frame}), got ${JSON.stringify(magic)}`);
  if (format !== FRAME_FORMAT_F32_RGB) {
    throw new ProtocolError(`frame ${frame} has payload format ${format}, this page reads format ${FRAME_FORMAT_F32_RGB} (linear RGB f32)`, { fatal: true });
  }
  expectLength(`frame ${frame} of ${n} vertices`, buf, HEADER_BYTES + 12 * n);
  return { frame, n, radiance: view(Float32Array, buf, HEADER_BYTES, 3 * n) };
}

/**
 * Decodes an image message (`PLVR`): a PNG with its kind.
 * @param {ArrayBuffer} buf
 * @returns {{kind: 'reference'|'heatmap'|'vertex', number: number, png: Uint8Array}} `number`: the pass's spp, or the vertex index
 * @throws {ProtocolError} a wrong magic, an unknown kind or a wrong length
 */
export function decodeImage(buf) {
  const { magic, words: [kind, number, len] } = decodeHeader(buf);
  if (magic !== MAGIC.image) throw new ProtocolError(`expected an image message (${MAGIC.image}), got ${JSON.stringify(magic)}`);
  if (!(kind in IMAGE_KINDS)) throw new ProtocolError(`image message of unknown kind ${kind}`);
  expectLength(`image of kind ${kind}`, buf, HEADER_BYTES + len);
  return { kind: IMAGE_KINDS[kind], number, png: new Uint8Array(buf, HEADER_BYTES, len) };
}

/**
 * Decodes any binary message by its magic.
 * @param {ArrayBuffer} buf
 * @returns {{type: 'mesh'|'frame'|'image', message: object}}
 * @throws {ProtocolError} an unknown magic or any error of the decoders above
 */
export function decodeBinary(buf) {
  const { magic } = decodeHeader(buf);
  if (magic === MAGIC.mesh) return { type: 'mesh', message: decodeMesh(buf) };
  if (magic === MAGIC.frame) return { type: 'frame', message: decodeFrame(buf) };
  if (magic === MAGIC.image) return { type: 'image', message: decodeImage(buf) };
  throw new ProtocolError(`binary message with unknown magic ${JSON.stringify(magic)}`);
}

/**
 * Parses a text message of the server.
 * @param {string} text
 * @returns {{type: string}} the message object
 * @throws {ProtocolError} not JSON, or no `type`
 */
export function parseServerMessage(text) {
  let m;
  try {
    m = JSON.parse(text);
  } catch (e) {
    throw new ProtocolError(`malformed text message from the server: ${e.message}`);
  }
  if (!m || typeof m.type !== 'string') throw new ProtocolError('text message from the server without a `type`');
  return m;
}

/**
 * Checks the `hello` message's protocol version (`hello.protocol`).
 * @param {object} hello
 * @throws {ProtocolError} (fatal) another version than {@link BINARY_VERSION}
 */
export function checkHello(hello) {
  if (hello.protocol !== undefined && hello.protocol !== BINARY_VERSION) throw versionError('the server (hello)', hello.protocol);
  if (!Array.isArray(hello.lights) || hello.lights.length === 0) throw new ProtocolError('hello: the scene has no `lights`');
}

/**
 * A light as the server wants it (`LightMsg`: the scene file's `[[lights]]`).
 * @param {number[][]} vertices world polygon, in order
 * @param {number[]} radiance linear RGB
 * @param {boolean} twoSided
 * @returns {{vertices: number[][], radiance: number[], two_sided: boolean}}
 */
export function lightMessage(vertices, radiance, twoSided) {
  return { vertices, radiance: [...radiance], two_sided: Boolean(twoSided) };
}

/**
 * An `update` message. Only the given fields are sent; `lights` replaces
 * ALL of the client's lights on the server, so give every light.
 * @param {{lights?: object[], camera?: object, method?: string, order?: number, materials?: Object<string, string>}} fields
 * @returns {string} JSON text
 * @throws {Error} when no field is given (the server refuses an empty update)
 */
export function encodeUpdate(fields) {
  const msg = { type: 'update' };
  for (const key of ['lights', 'camera', 'method', 'order', 'materials']) {
    if (fields[key] !== undefined && fields[key] !== null) msg[key] = fields[key];
  }
  if (Object.keys(msg).length === 1) throw new Error('encodeUpdate: give at least one field');
  return JSON.stringify(msg);
}

/**
 * A `reference` message (check against ground truth).
 * @param {number} spp samples per pixel, a perfect square ≤ 1024
 * @param {number} exposure stops
 * @returns {string} JSON text
 */
export function encodeReference(spp, exposure) {
  return JSON.stringify({ type: 'reference', spp, exposure });
}

/** @returns {string} the `cancel_reference` message */
export function encodeCancelReference() {
  return JSON.stringify({ type: 'cancel_reference' });
}

/**
 * A `vertex` message (the BSPVT cube map of a shading point).
 * @param {number} index mesh vertex
 * @returns {string} JSON text
 */
export function encodeVertex(index) {
  return JSON.stringify({ type: 'vertex', index });
}
