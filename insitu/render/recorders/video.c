/* Video recorder: frames are encoded as they arrive into an MP4 through
 * libavcodec/libavformat, linked in (no ffmpeg process forked inside an MPI
 * job), so no frame ever sits on disk.  H.264 through libx264 when the
 * libavcodec build has it (Debian's does), else MPEG-4 part 2 with a warning.
 *
 * Encoding runs on a worker thread of the driver: frame() copies the finished
 * RGBA frame into a hand-over buffer (waiting only while the worker has not
 * yet taken the previous one) and returns; the worker converts it to YUV
 * 4:2:0 (libswscale), encodes it and writes the packets, overlapping the
 * solver's next steps.  At most one frame waits and one is being encoded, so
 * memory stays flat and a slow encoder slows the caller down instead of
 * queueing frames.  A failure of the worker is reported by the next frame()
 * or by close().  If the thread cannot be started, frames are encoded in the
 * caller's thread.
 *
 * The MP4 is fragmented (a fragment at every key frame and at most every
 * 0.5 s of movie time, each flushed to the file when it is complete) and
 * written through the io seam (ins_append, a custom AVIOContext): if the disk
 * fills or the solver dies, the fragments written so far stay playable, and
 * a failed write is reported by the next frame() or close().  It is written
 * to "<path>.part" and renamed at close. */
#include "alloc.h"
#include "clock.h"
#include "io.h"
#include "render.h"
#include <stdio.h>

#ifdef INS_HAVE_VIDEO
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/imgutils.h>
#include <libavutil/opt.h>
#include <libswscale/swscale.h>
#include "worker.h"

typedef struct video_priv {
  ins_job job;          /* first: the worker's job (encode the frame in `pending`) */
  AVFormatContext *fmt;
  AVCodecContext *cc;
  AVStream *st;
  AVFrame *frame;
  AVPacket *pkt;
  struct SwsContext *sws;
  char part[1100];
  bool header_written;
  /* hand-over to the encoder thread (a core worker; the fields below
   * thread_started are guarded by its lock) */
  uint8_t *pending;     /* one RGBA frame */
  int width, height;
  ins_worker *w;
  bool thread_started;  /* frames are encoded on w */
  bool has_pending;
  int64_t pending_pts;
  int err_rc;           /* first failure of the encoder (0: none) */
  const char *err_what;
  int64_t bytes;
  double write_s, work_s;
  /* the file: written through the io seam (io.c), each buffer whole or not at
   * all; its first failure keeps the seam's message (path, errno) */
  ins_append *out;
  ins_err io_err;
  bool io_failed;
} video_priv;

/* AVIO write callback (caller's or encoder thread): into the .part file. */
#if LIBAVFORMAT_VERSION_MAJOR >= 61
static int avio_write_cb(void *opaque, const uint8_t *buf, int n) {
#else
static int avio_write_cb(void *opaque, uint8_t *buf, int n) {
#endif
  video_priv *v = opaque;
  if (v->io_failed) return AVERROR(EIO);
  if (ins_append_write(&v->io_err, v->out, buf, (size_t)n) != INS_OK) {
    v->io_failed = true;
    return AVERROR(EIO);
  }
  return n;
}

static ins_status av_fail(ins_err *e, const ins_recorder *r, const char *what, int rc) {
  const video_priv *v = r->priv;
  if (v && v->io_failed) /* the file's own failure names the file and the errno */
    return INS_ERR(e, INS_ERR_IO, "video %s: %s failed: %s", r->path, what, v->io_err.msg);
  char buf[AV_ERROR_MAX_STRING_SIZE] = {0};
  av_strerror(rc, buf, sizeof buf);
  return INS_ERR(e, INS_ERR_IO, "video %s: %s failed: %s", r->path, what, buf);
}

/* Write out the packets the encoder has ready.  No ins_err here: this runs on
 * the worker thread too.  Returns a negative AVERROR and names the step. */
static int drain_rc(video_priv *v, int64_t *bytes, double *write_s, const char **what) {
  for (;;) {
    int rc = avcodec_receive_packet(v->cc, v->pkt);
    if (rc == AVERROR(EAGAIN) || rc == AVERROR_EOF) return 0;
    if (rc < 0) {
      *what = "encoding";
      return rc;
    }
    av_packet_rescale_ts(v->pkt, v->cc->time_base, v->st->time_base);
    v->pkt->stream_index = v->st->index;
    int64_t size = v->pkt->size;
    double t0 = ins_now();
    rc = av_interleaved_write_frame(v->fmt, v->pkt);
    *write_s += ins_now() - t0;
    if (rc >= 0 && v->io_failed) rc = AVERROR(EIO); /* the file failed under the muxer */
    if (rc < 0) {
      *what = "writing";
      return rc;
    }
    *bytes += size;
  }
}

/* Convert and encode the frame in v->pending (pts), then release the buffer. */
static int encode_pending(video_priv *v, int64_t pts, int64_t *bytes, double *write_s,
                          const char **what) {
  int rc = av_frame_make_writable(v->frame);
  if (rc < 0) {
    *what = "preparing a frame";
    return rc;
  }
  const uint8_t *src[1] = {v->pending};
  const int stride[1] = {4 * v->width};
  sws_scale(v->sws, src, stride, 0, v->height, v->frame->data, v->frame->linesize);
  if (v->thread_started) { /* the caller may fill the buffer again */
    ins_worker_lock(v->w);
    v->has_pending = false;
    ins_worker_notify(v->w);
    ins_worker_unlock(v->w);
  }
  v->frame->pts = pts;
  rc = avcodec_send_frame(v->cc, v->frame);
  if (rc < 0) {
    *what = "encoding";
    return rc;
  }
  return drain_rc(v, bytes, write_s, what);
}

/* The frame handed over, on the encoder thread. */
static ins_status encoder_run(ins_job *j) {
  video_priv *v = (video_priv *)j;
  ins_worker_lock(v->w);
  if (!v->has_pending) { /* nothing handed over */
    ins_worker_unlock(v->w);
    return INS_OK;
  }
  int64_t pts = v->pending_pts;
  bool failed = v->err_rc != 0;
  if (failed) { /* after a failure frames are dropped */
    v->has_pending = false;
    ins_worker_notify(v->w);
  }
  ins_worker_unlock(v->w);
  if (failed) return INS_OK;
  double t0 = ins_now(), write_s = 0;
  int64_t bytes = 0;
  const char *what = NULL;
  int rc = encode_pending(v, pts, &bytes, &write_s, &what);
  ins_worker_lock(v->w);
  if (v->has_pending && rc < 0) v->has_pending = false; /* failed before the release */
  v->bytes += bytes;
  v->write_s += write_s;
  v->work_s += ins_now() - t0;
  if (rc < 0 && v->err_rc == 0) {
    v->err_rc = rc;
    v->err_what = what;
  }
  ins_worker_notify(v->w);
  ins_worker_unlock(v->w);
  return INS_OK;
}

/* Copy the worker's counters into the recorder; returns its failure, if any. */
static int sync_counters(ins_recorder *r, video_priv *v, const char **what) {
  r->bytes = v->bytes;
  r->write_seconds = v->write_s;
  r->background_seconds = v->thread_started ? v->work_s : 0;
  *what = v->err_what;
  return v->err_rc;
}

static ins_status video_open(ins_err *e, ins_recorder *r) {
  INS_CHECK(e, r->width % 2 == 0 && r->height % 2 == 0, INS_ERR_ARG,
            "video %s: width and height must be even (got %dx%d)", r->path, r->width, r->height);
  if (av_log_get_level() == AV_LOG_INFO) av_log_set_level(AV_LOG_ERROR); /* keep the solver's log clean */
  video_priv *v = ins_calloc(1, sizeof *v);
  INS_CHECK(e, v, INS_ERR_NOMEM, "video: out of memory");
  r->priv = v;
  snprintf(v->part, sizeof v->part, "%s.part", r->path);
  INS_TRY(ins_recorder_mkdir_for(e, r->path));
  const AVCodec *codec = avcodec_find_encoder_by_name(r->codec);
  if (!codec && strcmp(r->codec, "libx264") == 0) {
    codec = avcodec_find_encoder_by_name("mpeg4");
    snprintf(r->warning, sizeof r->warning,
             "video %s: libavcodec has no libx264 encoder, using mpeg4 (MPEG-4 part 2) instead",
             r->path);
  }
  INS_CHECK(e, codec, INS_ERR_UNSUPPORTED, "video %s: libavcodec has no encoder '%s'", r->path,
            r->codec);
  snprintf(r->used_codec, sizeof r->used_codec, "%s", codec->name);
  int rc = avformat_alloc_output_context2(&v->fmt, NULL, "mp4", v->part);
  if (rc < 0 || !v->fmt) return av_fail(e, r, "creating the MP4 muxer", rc);
  v->st = avformat_new_stream(v->fmt, NULL);
  v->cc = avcodec_alloc_context3(codec);
  v->frame = av_frame_alloc();
  v->pkt = av_packet_alloc();
  INS_CHECK(e, v->st && v->cc && v->frame && v->pkt, INS_ERR_NOMEM, "video: out of memory");
  AVRational fps = av_d2q(r->fps, 100000);
  v->cc->width = r->width;
  v->cc->height = r->height;
  v->cc->time_base = av_inv_q(fps);
  v->cc->framerate = fps;
  v->cc->pix_fmt = AV_PIX_FMT_YUV420P;
  v->cc->gop_size = (int)(r->fps + 0.5) > 0 ? (int)(r->fps + 0.5) : 1;
  v->cc->max_b_frames = 0;
  v->cc->thread_count = 0;
  if (strcmp(codec->name, "libx264") == 0) {
    av_opt_set(v->cc->priv_data, "preset", r->preset, 0);
    av_opt_set_int(v->cc->priv_data, "crf", r->crf, 0);
  } else {
    v->cc->bit_rate = r->bitrate;
  }
  if (v->fmt->oformat->flags & AVFMT_GLOBALHEADER) v->cc->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
  rc = avcodec_open2(v->cc, codec, NULL);
  if (rc < 0) return av_fail(e, r, "opening the encoder", rc);
  rc = avcodec_parameters_from_context(v->st->codecpar, v->cc);
  if (rc < 0) return av_fail(e, r, "setting the stream parameters", rc);
  v->st->time_base = v->cc->time_base;
  INS_TRY(ins_append_open(e, v->part, &v->out));
  {
    const int bufsize = 1 << 15;
    uint8_t *iobuf = av_malloc(bufsize);
    INS_CHECK(e, iobuf, INS_ERR_NOMEM, "video: out of memory");
    v->fmt->pb = avio_alloc_context(iobuf, bufsize, 1, v, NULL, avio_write_cb, NULL);
    if (!v->fmt->pb) {
      av_free(iobuf);
      return INS_ERR(e, INS_ERR_NOMEM, "video: out of memory");
    }
  }
  /* every fragment reaches the file when it is complete (no byte waits in
   * the AVIO buffer) */
  v->fmt->flags |= AVFMT_FLAG_FLUSH_PACKETS;
  v->fmt->flush_packets = 1;
  AVDictionary *opts = NULL;
  /* a fragment at every key frame and at most every 0.5 s: a killed run or a
   * full disk loses the frames of the last fragment at most */
  av_dict_set(&opts, "movflags", "frag_keyframe+empty_moov+default_base_moof", 0);
  av_dict_set(&opts, "frag_duration", "500000", 0);
  rc = avformat_write_header(v->fmt, &opts);
  av_dict_free(&opts);
  if (rc < 0) return av_fail(e, r, "writing the MP4 header", rc);
  v->header_written = true;
  v->frame->format = AV_PIX_FMT_YUV420P;
  v->frame->width = r->width;
  v->frame->height = r->height;
  rc = av_frame_get_buffer(v->frame, 0);
  if (rc < 0) return av_fail(e, r, "allocating a frame", rc);
  v->sws = sws_getContext(r->width, r->height, AV_PIX_FMT_RGBA, r->width, r->height,
                          AV_PIX_FMT_YUV420P, SWS_POINT, NULL, NULL, NULL);
  INS_CHECK(e, v->sws, INS_ERR_NOMEM, "video: no RGBA -> YUV420P converter");
  v->width = r->width;
  v->height = r->height;
  v->pending = ins_malloc((size_t)r->width * r->height * 4);
  INS_CHECK(e, v->pending, INS_ERR_NOMEM, "video: out of memory for a %dx%d frame", r->width,
            r->height);
  /* one frame encoding and the next handed over at the most */
  static const ins_worker_opts wopts = {.what = "video encoder", .max_jobs = 2};
  ins_err scratch; /* without the thread, frames are encoded in the caller's */
  v->job.run = encoder_run;
  v->thread_started = ins_worker_create(&scratch, &wopts, &v->w) == INS_OK;
  return INS_OK;
}

static ins_status video_frame(ins_err *e, ins_recorder *r, const ins_frame *f) {
  video_priv *v = r->priv;
  const char *what = NULL;
  size_t nbytes = (size_t)f->width * f->height * 4;
  if (!v->thread_started) { /* encode here */
    memcpy(v->pending, f->rgba, nbytes);
    int rc = encode_pending(v, r->frames, &v->bytes, &v->write_s, &what);
    if (rc < 0) v->err_rc = rc, v->err_what = what;
    rc = sync_counters(r, v, &what);
    return rc < 0 ? av_fail(e, r, what, rc) : INS_OK;
  }
  ins_worker_lock(v->w);
  while (v->has_pending && v->err_rc == 0) ins_worker_wait(v->w);
  int rc = sync_counters(r, v, &what);
  ins_worker_unlock(v->w);
  if (rc < 0) return av_fail(e, r, what, rc);
  memcpy(v->pending, f->rgba, nbytes); /* the worker does not touch it now */
  ins_worker_lock(v->w);
  v->pending_pts = r->frames;
  v->has_pending = true;
  ins_worker_unlock(v->w);
  ins_worker_submit(v->w, &v->job);
  return INS_OK;
}

static ins_status video_close(ins_err *e, ins_recorder *r) {
  video_priv *v = r->priv;
  if (!v) return INS_OK;
  ins_status st = INS_OK;
  ins_worker_destroy(&v->w); /* the worker finishes the frame it has, then stops */
  const char *what = NULL;
  int rc = sync_counters(r, v, &what);
  if (rc < 0 && !r->failed) st = av_fail(e, r, what, rc);
  if (v->header_written && !r->failed && st == INS_OK) {
    rc = avcodec_send_frame(v->cc, NULL);
    if (rc >= 0) rc = drain_rc(v, &v->bytes, &v->write_s, &what);
    else what = "flushing the encoder";
    if (rc < 0) st = av_fail(e, r, what, rc);
    sync_counters(r, v, &what);
  }
  if (v->header_written) {
    int rc = av_write_trailer(v->fmt);
    if (rc < 0 && st == INS_OK && !r->failed) st = av_fail(e, r, "finishing the MP4", rc);
  }
  bool had_file = v->fmt && v->fmt->pb;
  if (had_file) {
    avio_flush(v->fmt->pb);
    if (v->io_failed && st == INS_OK && !r->failed) st = av_fail(e, r, "writing", AVERROR(EIO));
    av_freep(&v->fmt->pb->buffer);
    avio_context_free(&v->fmt->pb);
  }
  ins_append_close(&v->out);
  /* the fragments written so far are playable even after a failure */
  if (had_file && r->frames > 0 && rename(v->part, r->path) != 0 && st == INS_OK)
    st = INS_ERR(e, INS_ERR_IO, "video %s: renaming %s failed", r->path, v->part);
  if (had_file && r->frames == 0) remove(v->part);
  if (!had_file) ins_append_close(&v->out);
  ins_free(v->pending);
  sws_freeContext(v->sws);
  av_frame_free(&v->frame);
  av_packet_free(&v->pkt);
  avcodec_free_context(&v->cc);
  avformat_free_context(v->fmt);
  ins_free(v);
  r->priv = NULL;
  return st;
}

const ins_rec_driver ins_rec_video_ops = {.type = "video",
                                            .default_path = "%s.mp4",
                                            .open = video_open,
                                            .frame = video_frame,
                                            .close = video_close};
#else
const ins_rec_driver ins_rec_video_ops = {.type = "video",
                                            .default_path = "%s.mp4",
                                            .missing = "the library was built without libavcodec/libavformat"};
#endif
