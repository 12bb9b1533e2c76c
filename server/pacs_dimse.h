// DIMSE query/retrieve for a PACS without DICOMweb (--pacs-dimse AE@host:port), on DCMTK's DcmSCU:
// C-FIND (Study Root) at study and series level, and C-GET of a series. C-GET brings the images
// back over the same association as C-STORE sub-operations, so SurLens needs no inbound port and
// the PACS needs no entry for SurLens's own SCP (C-MOVE would need both). Each image is written to
// <state>/tmp and renamed into the archive as it arrives. One association per call; Nagle's
// algorithm is off (TCP_NODELAY, see docs/PACS.md).
#pragma once

#include <memory>

#include "server/pacs_client.h"

namespace surlens::server {

// `calling_ae`: SurLens's AE title.
std::unique_ptr<PacsClient> MakeDimseClient(const std::string& calling_ae,
                                            const std::string& called_ae, const std::string& host,
                                            int port);

}  // namespace surlens::server
